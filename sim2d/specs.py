"""World spec strings such as `maze:seed=7,rows=5` or `crates:seed=3,crates=3`: one parser.

`parse_spec(text, name, defaults, int_keys, example)` reads `name` or `name:key=value,...` into
{key: int or float}, each error one line that starts with the spec (unknown key with a
did-you-mean, missing value, key given twice, not a number). `spec_string` writes the canonical
form back, every key spelt out.

A value may be a range `lo..hi` (`maze:rows=3,cols=3,cell=0.45..0.8,loops=0..0.4`): parsed as a
`SpecRange`, then drawn by `draw_ranges` from the spec's own seed, uniformly (integers: every
value from lo to hi alike), so one spec names a family of worlds and each seed one member of
it; the world's canonical name holds the values drawn.
"""

from __future__ import annotations

import difflib
import zlib
from dataclasses import dataclass

import numpy as np

from .errors import WorldError


@dataclass(frozen=True)
class SpecRange:
    """A spec value `lo..hi`, drawn per seed by `draw_ranges`."""

    lo: float
    hi: float


def draw_ranges(params: dict, seed: int, int_keys) -> dict:
    """`params` with every `SpecRange` replaced by a value drawn from `seed` (and the key's name,
    so adding a range to a spec does not change the others' draws). Floats keep 4 decimals."""
    out = dict(params)
    for key, value in params.items():
        if isinstance(value, SpecRange):
            rng = np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(key.encode())]))
            if key in int_keys:
                out[key] = int(rng.integers(int(value.lo), int(value.hi) + 1))
            else:
                out[key] = round(float(rng.uniform(value.lo, value.hi)), 4)
    return out


def parse_spec(text: str, name: str, defaults: dict, int_keys, example: str) -> dict:
    """The values a spec gives (only those it names), checked against `defaults`' keys."""
    text = str(text).strip()
    head, _, body = text.partition(":")
    if head.strip() != name:
        raise WorldError(f"{text}: {_starts_with(name, example)}")
    keys = tuple(defaults)
    params: dict = {}
    for item in (body.split(",") if body.strip() else []):
        key, eq, value = (s.strip() for s in item.partition("="))
        if not key:
            raise WorldError(f"{text}: empty item in the spec; write key=value pairs separated by commas")
        if key not in defaults:
            hint = difflib.get_close_matches(key, keys, n=1)
            suggestion = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise WorldError(f"{text}: unknown key '{key}'{suggestion}; keys: {', '.join(keys)}")
        if not eq or not value:
            raise WorldError(f"{text}: '{key}' needs a value, as in {key}={defaults[key]}")
        if key in params:
            raise WorldError(f"{text}: '{key}' given twice")
        try:
            if ".." in value and key != "seed":
                lo, hi = (v.strip() for v in value.split("..", 1))
                lo, hi = (int(lo), int(hi)) if key in int_keys else (float(lo), float(hi))  # type: ignore[assignment]  # the numbers of the two strings
                if not lo <= hi:
                    raise WorldError(f"{text}: {key}={value}: a range lo..hi needs lo <= hi")
                params[key] = SpecRange(lo, hi)  # type: ignore[arg-type]  # the numbers of the two strings
            else:
                params[key] = int(value) if key in int_keys else float(value)
        except ValueError:
            kind = ("an integer" if key in int_keys else "a number") + ("" if key == "seed" else " or a range lo..hi")
            raise WorldError(f"{text}: {key} must be {kind}, got {value!r}") from None
    return params


def spec_string(name: str, defaults: dict, **params) -> str:
    """The canonical spec of `params` over `defaults`: `name:key=value,...`, every key spelt out."""
    values = {**defaults, **params}
    return f"{name}:" + ",".join(f"{k}={_number(values[k])}" for k in defaults)


def _starts_with(name: str, example: str) -> str:
    what = {"maze": "a maze spec", "crates": "a crate arena spec"}.get(name, f"a {name} spec")
    return f"{what} starts with '{name}:' (e.g. {example})"


def _number(value) -> str:
    """Shortest text that reads back as the same number ("0.6", "4")."""
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() else repr(value)
    return str(value)
