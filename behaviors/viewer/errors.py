"""The viewer's one error type: bad input that the command line prints as one line (exit 2)."""

from __future__ import annotations

from ..errors import BotlabError


class ViewerError(BotlabError):
    """A folder that is not a run, a port in use, a bad host: the message says which and what to do."""
