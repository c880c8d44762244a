"""Argparse types that validate: every number a `botlab` command takes is checked where it is
parsed, so a bad one (`--seed -3`, `--timeout nan`, `--workers 0`) is a one-line error with exit
status 2 before anything runs, never a traceback from deep inside the work.

    p.add_argument("--seed", type=non_negative_int)
    p.add_argument("--timeout", type=positive_float)      # seconds; finite and > 0

`BotlabParser` prints argparse's own errors as one line too (`botlab sim: --seed: ...`).
"""

from __future__ import annotations

import argparse
import math
import re


class BotlabParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr, exit status 2: `PROG: problem
    (see PROG --help)`, not argparse's usage block. Subcommands inherit the class."""

    def error(self, message: str):
        # "argument --seed: must be ..." -> "--seed: must be ...": the flag is the subject.
        message = re.sub(r"^argument ([^:]+): ", r"\1: ", message)
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _number(raw: str, kind):
    try:
        return kind(raw)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {'a whole number' if kind is int else 'a number'}, "
                                         f"got {raw!r}") from None


def int_at_least(low: int):
    """The type of an integer flag that must be >= `low` (a count, a seed)."""
    def parse(raw: str) -> int:
        value = _number(raw, int)
        if value < low:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {low}, got {value}")
        return value
    parse.__name__ = f"int_at_least_{low}"     # how argparse and a traceback name it
    return parse


non_negative_int = int_at_least(0)             # seeds, collision budgets
positive_int = int_at_least(1)                 # counts: laps, particles, workers, episodes


def _finite_float(raw: str) -> float:
    value = _number(raw, float)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {raw}")
    return value


def positive_float(raw: str) -> float:
    """A finite number > 0 (durations [s], sizes [m])."""
    value = _finite_float(raw)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {raw}")
    return value


def non_negative_float(raw: str) -> float:
    """A finite number >= 0 (rates [Hz] where 0 is off, noise variances, radii [m])."""
    value = _finite_float(raw)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {raw}")
    return value


def fraction(raw: str) -> float:
    """A number in 0..1 (a success rate)."""
    value = _finite_float(raw)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a fraction in 0..1, got {raw}")
    return value


def port(raw: str) -> int:
    """A TCP port 0..65535 (0: any free port)."""
    value = _number(raw, int)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 0..65535 (0: any free port), got {value}")
    return value


def positive_int_list(raw: str) -> list[int]:
    """`1,2,4` -> [1, 2, 4], each >= 1 (worker counts)."""
    try:
        values = [positive_int(v) for v in raw.split(",")]
    except argparse.ArgumentTypeError as e:
        raise argparse.ArgumentTypeError(
            f"expected whole numbers >= 1 separated by commas, got {raw!r} ({e})") from None
    return values


__all__ = ["BotlabParser", "fraction", "int_at_least", "non_negative_float", "non_negative_int",
           "port", "positive_float", "positive_int", "positive_int_list"]
