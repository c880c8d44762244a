"""What every `botlab` command shares: exit codes, printing a result, `--set`, the errors, and
argparse types that validate.

    EXIT_OK, EXIT_FAILED, EXIT_USAGE          0 success, 1 the work failed, 2 bad usage or input
    emit(args, payload, human)                one JSON object on stdout with --json, else the text
    parse_sets(["robot.slip=0.1"])            --set KEY=VALUE -> nested options
    raise UsageError("...")                   bad input: `botlab COMMAND: ...`, exit 2

Every number a command takes is checked where it is parsed, so a bad one (`--seed -3`,
`--timeout nan`, `--workers 0`) is a one-line error with exit status 2 before anything runs,
never a traceback from deep inside the work:

    p.add_argument("--seed", type=non_negative_int)
    p.add_argument("--timeout", type=positive_float)      # seconds; finite and > 0

`BotlabParser` prints argparse's own errors as one line too (`botlab sim: --seed: ...`).

This module imports no command module (they import it), and of botlab at import time only
`behaviors.errors` (`load_mission_arg` loads the mission loader when called), so any of them
may use it without an import circle.
"""

from __future__ import annotations

import argparse
import json
import math
import re

import yaml

from ..errors import BotlabError

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
EXIT_INTERRUPTED = 130


class UsageError(BotlabError):
    """Bad command-line input; the message is printed as is and the exit status is 2."""


def parse_sets(items: list[str]) -> dict:
    """`["robot.slip=0.1", "seed=3"]` -> nested options `{"robot": {"slip": 0.1}, "seed": 3}`."""
    options: dict = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set {item!r}: expected key=value, for example --set robot.slip=0.1")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        parts = key.split(".")
        node = options
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise UsageError(f"--set {item!r}: {part} is not a group of options")
        node[parts[-1]] = value
    return options


def flat(nested: dict, prefix: str = "") -> dict:
    """{"robot": {"seed": 3}} -> {"robot.seed": 3}: --set keys as the loader takes them."""
    out = {}
    for k, v in nested.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flat(v, key + "."))
        else:
            out[key] = v
    return out


def mission_overrides(sets, world: str | None = None, backend: str | None = None) -> dict | None:
    """The loader's overrides of a command: --set KEY=VALUE, and --world and --backend as the
    robot options they replace."""
    overrides = flat(parse_sets(sets)) if sets else {}
    if world:
        overrides["robot.world"] = world
    if backend:
        overrides["robot.backend"] = backend
    return overrides or None


def load_mission_arg(path, sets, world: str | None = None, backend: str | None = None):
    """The mission a command names (a file, or the name of a shipped mission), validated with the
    --set overrides, --world (its places are the ones the mission's place names are checked
    against) and --backend (its options the ones the robot options are checked against).
    MissionError (a BotlabError) when it does not validate."""
    from ..mission import load_mission
    from ..shipped import resolve
    return load_mission(resolve(path), overrides=mission_overrides(sets, world=world, backend=backend))


def emit(args, payload: dict, human: str) -> None:
    """Print the result: JSON on stdout with --json, else the human text on stdout."""
    if getattr(args, "json", False):
        print(json.dumps(payload, indent=None, sort_keys=True))
    else:
        print(human)


class BotlabParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr, exit status 2: `PROG: problem
    (see PROG --help)`, not argparse's usage block. Subcommands inherit the class."""

    #: The name its errors go by, when not `prog`: `botlab bench`'s targets report as `botlab
    #: bench`, as they did when the target was an argument.
    error_prog: str | None = None

    def error(self, message: str):
        # "argument --seed: must be ..." -> "--seed: must be ...": the flag is the subject.
        message = re.sub(r"^argument ([^:]+): ", r"\1: ", message)
        prog = self.error_prog or self.prog
        self.exit(2, f"{prog}: {message} (see {prog} --help)\n")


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


__all__ = ["EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_USAGE", "BotlabError", "BotlabParser", "UsageError",
           "emit", "flat", "fraction", "int_at_least", "load_mission_arg", "mission_overrides", "non_negative_float",
           "non_negative_int", "parse_sets", "port", "positive_float", "positive_int", "positive_int_list"]
