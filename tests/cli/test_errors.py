"""Bad input is a BotlabError (behaviors.errors), whichever layer finds it: `main` catches that one
class (and hal's HalError) and prints `botlab COMMAND: MESSAGE`, exit 2, the message on the lines
below when it has several. The commands do not convert one error into another to get there."""

from __future__ import annotations

import argparse

import pytest

from botlab import hal
from botlab.behaviors.bench.targets import TargetError
from botlab.behaviors.cli import build_parser, main
from botlab.behaviors.cli.common import UsageError
from botlab.behaviors.compete.batch import PlanError
from botlab.behaviors.compete.engines import EngineError
from botlab.behaviors.compete.report import ReportError
from botlab.behaviors.compete.table import TableError
from botlab.behaviors.errors import BotlabError
from botlab.behaviors.mission import MissionError
from botlab.behaviors.replay import ReplayError
from botlab.behaviors.runner import RunError
from botlab.behaviors.viewer.errors import ViewerError

ERRORS = [UsageError, MissionError, RunError, ReplayError, TargetError, ViewerError, PlanError, EngineError,
          TableError, ReportError]


@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__name__)
def test_every_error_a_command_reports_is_a_botlab_error(cls):
    assert issubclass(cls, BotlabError)


def test_target_error_is_still_a_value_error():
    assert issubclass(TargetError, ValueError)


def _failing(monkeypatch, command: str, error: Exception):
    """`botlab COMMAND` whose work raises `error`."""
    def boom(args):
        raise error
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    sub.choices[command].set_defaults(func=boom)
    monkeypatch.setattr("botlab.behaviors.cli.build_parser", lambda: parser)


@pytest.mark.parametrize("error, printed", [
    (MissionError(["m.yaml:3:5: tree: unknown node type 'sequnce' (did you mean 'sequence'?)"]),
     "botlab tree: m.yaml:3:5: tree: unknown node type 'sequnce' (did you mean 'sequence'?)\n"),
    (MissionError(["first problem", "second problem"]), "botlab tree:\nfirst problem\nsecond problem\n"),
    (RunError("unknown place 'cp9'"), "botlab tree: unknown place 'cp9'\n"),
    (hal.HalError("no such port"), "botlab tree: no such port\n"),
])
def test_main_prints_a_botlab_error_as_one_message_and_exits_2(monkeypatch, capsys, error, printed):
    _failing(monkeypatch, "tree", error)
    assert main(["tree", "m.yaml"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == printed


def test_a_programming_error_stays_a_traceback(monkeypatch):
    _failing(monkeypatch, "tree", KeyError("bug"))
    with pytest.raises(KeyError):
        main(["tree", "m.yaml"])
