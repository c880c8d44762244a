"""Every number a `botlab` command takes is validated where argparse parses it (behaviors.cli.common):
a bad one is one line on stderr and exit status 2, before anything runs."""

from __future__ import annotations

import argparse

import pytest

from botlab.behaviors.cli import common
from botlab.behaviors.cli import build_parser, main

#: hal's emulator declares its own flags (hal may not import behaviors); PicoEmulator checks them.
HAL_PARSERS = {"emulate"}


def _subcommands():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _parsers():
    """(command, the words before its options, parser) for every command and every subcommand
    (`bench sim`, ...: their errors name the command, `botlab bench: --seed: ...`)."""
    for name, parser in _subcommands().items():
        yield name, [name], parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub, subparser in action.choices.items():
                    yield name, [name, sub], subparser


def _numeric_flags():
    """(command, words, parser, action) for every option whose value is a number."""
    for name, words, parser in _parsers():
        for action in parser._actions:
            if action.option_strings and action.type is not None and action.type is not str:
                yield name, words, parser, action


def _positionals(parser) -> list[str]:
    """Values for a command's positionals that parse (their first choice, else a word)."""
    return [str(next(iter(a.choices))) if a.choices else "x"
            for a in parser._actions if not a.option_strings and not isinstance(a, argparse._SubParsersAction)]


def test_every_numeric_flag_has_a_validating_type():
    raw = [f"botlab {' '.join(words)} {action.option_strings[-1]}" for name, words, _, action in _numeric_flags()
           if action.type in (int, float) and name not in HAL_PARSERS]
    assert raw == [], "use a type from behaviors.cli.common (non_negative_int, positive_float, ...)"
    assert sum(1 for _ in _numeric_flags()) >= 25


@pytest.mark.parametrize("bad", ["-3", "nan", "inf", "three"])
def test_a_bad_number_to_any_command_is_one_line_and_exit_2(bad, capsys):
    for name, words, parser, action in _numeric_flags():
        if name in HAL_PARSERS:
            continue
        flag = action.option_strings[-1]
        code = main([*words, *_positionals(parser), f"{flag}={bad}"])
        out, err = capsys.readouterr()
        assert code == 2 and out == "", (name, flag, bad, out, err)
        assert err.startswith(f"botlab {name}: {flag}: ") and len(err.splitlines()) == 1, (name, flag, err)
        assert "Traceback" not in err


def test_the_messages_say_the_rule_and_the_value(capsys):
    cases = {("sim", "--seed=-3"): "botlab sim: --seed: must be a whole number >= 0, got -3",
             ("sim", "--laps=0"): "botlab sim: --laps: must be a whole number >= 1, got 0",
             ("sim", "--timeout=nan"): "botlab sim: --timeout: must be a finite number, got nan",
             ("calibrate", "--steps=2"): "botlab calibrate: --steps: must be a whole number >= 3, got 2",
             ("calibrate", "--hold=-1"): "botlab calibrate: --hold: must be a finite number > 0, got -1",
             ("compete", "speed_run", "--min-success=2"): "botlab compete: --min-success: must be a fraction in 0..1, "
                                                          "got 2",
             ("bench", "compete", "--workers=1,0"): "botlab bench: --workers: expected whole numbers >= 1 separated by "
                                                     "commas, got '1,0' (must be a whole number >= 1, got 0)"}
    for argv, message in cases.items():
        assert main(list(argv)) == 2
        err = capsys.readouterr().err
        assert err == f"{message} (see botlab {argv[0]} --help)\n", argv


def test_argparse_own_errors_are_one_line_too(capsys):
    assert main(["replay", "log.lcm", "--slam", "ful"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("botlab replay: --slam: invalid choice: 'ful'") and len(err.splitlines()) == 1
    assert main(["run"]) == 2
    assert capsys.readouterr().err == ("botlab run: the following arguments are required: mission "
                                       "(see botlab run --help)\n")


def test_good_numbers_parse_to_their_values():
    args = build_parser().parse_args(["bench", "compete", "--workers", "1,4", "--episodes", "3"])
    assert args.workers == [1, 4] and args.episodes == 3
    args = build_parser().parse_args(["sim", "--seed", "0", "--camera-rate", "0", "--timeout", "2.5"])
    assert (args.seed, args.camera_rate, args.timeout) == (0, 0.0, 2.5)
    assert common.port("0") == 0 and common.fraction("1") == 1.0


@pytest.mark.parametrize("flag, message", [("--seed=-3", "seed must be a whole number >= 0, got -3"),
                                           ("--battery=nan", "battery_volts must be within what the ADC reads")])
def test_the_emulators_numbers_are_checked_before_it_starts(flag, message, capsys):
    assert main(["emulate", flag]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"botlab emulate: {message}") and len(err.splitlines()) == 1
