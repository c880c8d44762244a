"""The root of botlab's error classes: bad input that a command reports in one message.

    class MissionError(BotlabError): ...          # behaviors.mission
    class RunError(BotlabError): ...              # behaviors.runner

Every error that the `botlab` command line reports as bad input (exit status 2) derives from
`BotlabError`: the mission loader's, the runner's, the replay's, the benches' `--target`, the
viewer's, compete's. `botlab.behaviors.cli.main` catches this one class and prints `botlab
COMMAND: MESSAGE` (the message on the lines below when it has several). A library caller
catches the specific class, or `BotlabError` for all of them.

Not derived from it: hal's `HalError` (hal may not import behaviors; `main` catches it beside
this one), sim2d's and the plugins' errors (the commands turn those into a `UsageError`), and
programming errors, which stay tracebacks.
"""

from __future__ import annotations


class BotlabError(Exception):
    """Bad input or a run that cannot start: the message says what and, where it can, the fix."""


__all__ = ["BotlabError"]
