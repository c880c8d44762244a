"""The LCM type language: struct declarations in LCM's own syntax (`parse_lcm`), their
fingerprints by lcm-gen's algorithm, and each struct's encoder/decoder, compiled once.

Decoded values are plain dicts: integers and floats as Python numbers, booleans as bool, strings
as str, numeric arrays as numpy arrays (native byte order, LCM's element type), nested structs as
dicts and arrays of structs or strings as lists.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np

_U64 = (1 << 64) - 1


class LcmError(Exception):
    """A problem with an LCM type, a message or a log."""


class DecodeError(LcmError):
    """A payload that does not decode as its type."""


class EncodeError(LcmError):
    """A value that cannot be encoded as the type asked for."""


# =========================================================================================
# Types
# =========================================================================================

#: LCM primitive types: struct code, numpy dtype (big-endian), size in bytes. "string" is special.
PRIMITIVES: dict[str, tuple[str, str, int]] = {
    "int8_t": ("b", ">i1", 1),
    "int16_t": ("h", ">i2", 2),
    "int32_t": ("i", ">i4", 4),
    "int64_t": ("q", ">i8", 8),
    "byte": ("B", ">u1", 1),
    "boolean": ("b", ">i1", 1),
    "float": ("f", ">f4", 4),
    "double": ("d", ">f8", 8),
    "string": ("", "", 0),
}


@dataclass(frozen=True)
class Field:
    """One member of a struct: `type` is a primitive name or another struct's name; `dims`
    holds one entry per array dimension, an int (fixed size) or the name of an earlier integer
    field (variable size)."""

    name: str
    type: str
    dims: tuple[int | str, ...] = ()

    @property
    def is_primitive(self) -> bool:
        return self.type in PRIMITIVES


@dataclass(frozen=True, eq=False)
class StructType:
    """An LCM struct: its name, its generation (package), its non-const fields in order.

    `registry` resolves the names of nested struct types (same generation)."""

    name: str
    fields: tuple[Field, ...]
    package: str = ""
    registry: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def qualified_name(self) -> str:
        return f"{self.package}.{self.name}" if self.package else self.name

    def __repr__(self) -> str:
        return f"StructType({self.qualified_name}, {self.fingerprint:016x})"

    def field_names(self) -> list[str]:
        return [f.name for f in self.fields]

    def child(self, type_name: str) -> "StructType":
        try:
            return self.registry[type_name]
        except KeyError:
            raise LcmError(f"{self.qualified_name}: nested type '{type_name}' is not declared") from None

    # --- fingerprint (lcm-gen's algorithm; formats reference section b) -------------------
    def base_hash(self) -> int:
        v = 0x12345678
        for f in self.fields:
            v = _hash_string(v, f.name)
            if f.is_primitive:
                v = _hash_string(v, f.type)
            v = _hash_update(v, len(f.dims))
            for d in f.dims:
                v = _hash_update(v, 0 if isinstance(d, int) else 1)
                v = _hash_string(v, str(d))
        return v

    def _fingerprint(self, parents: tuple[str, ...]) -> int:
        if self.name in parents:
            return 0
        h = self.base_hash()
        for f in self.fields:
            if not f.is_primitive:
                h += self.child(f.type)._fingerprint(parents + (self.name,))
        h &= _U64
        return ((h << 1) + (h >> 63)) & _U64

    @property
    def fingerprint(self) -> int:
        cached = self.__dict__.get("_fp")
        if cached is None:
            cached = self._fingerprint(())
            object.__setattr__(self, "_fp", cached)
        return cached

    @property
    def has_utime(self) -> bool:
        return any(f.name == "utime" and f.type == "int64_t" and not f.dims for f in self.fields)

    # --- codec ----------------------------------------------------------------------------
    def decode(self, data: bytes | memoryview) -> dict:
        """A whole payload (8-byte fingerprint first) -> dict. Raises DecodeError."""
        buf = memoryview(data)
        if len(buf) < 8:
            raise DecodeError(f"{self.name}: payload of {len(buf)} bytes has no fingerprint")
        fp = struct.unpack_from(">Q", buf, 0)[0]
        if fp != self.fingerprint:
            raise DecodeError(f"{self.name}: fingerprint {fp:016x} is not {self.fingerprint:016x}")
        value, end = self.decode_fields(buf, 8)
        if end != len(buf):
            raise DecodeError(f"{self.name}: {len(buf) - end} trailing bytes after the message")
        return value

    def decode_fields(self, buf: memoryview, offset: int) -> tuple[dict, int]:
        try:
            return _decoder(self)(buf, offset)
        except (struct.error, ValueError, IndexError, UnicodeDecodeError) as e:
            raise DecodeError(f"{self.name}: {e}") from None

    def encode(self, value: dict) -> bytes:
        """dict -> payload (fingerprint first). Raises EncodeError."""
        out: list[bytes] = [struct.pack(">Q", self.fingerprint)]
        self.encode_fields(value, out)
        return b"".join(out)

    def encode_fields(self, value: dict, out: list[bytes]) -> None:
        if not isinstance(value, dict):
            raise EncodeError(f"{self.name}: expected a dict, got {type(value).__name__}")
        for f in self.fields:
            if f.name not in value:
                raise EncodeError(f"{self.name}: field '{f.name}' is missing")
            v = value[f.name]
            if not f.dims:
                _encode_scalar(self, f, v, out)
                continue
            shape = []
            for d in f.dims:
                if isinstance(d, int):
                    shape.append(d)
                else:
                    n = value.get(d)
                    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 0:
                        raise EncodeError(f"{self.name}.{f.name}: size field '{d}' = {n!r} is not a count")
                    shape.append(int(n))
            _encode_array(self, f, v, tuple(shape), out)


def _hash_update(v: int, c: int) -> int:
    if c > 127:
        c -= 256                            # lcm-gen hashes signed chars
    v = (((v << 8) ^ (v >> 55)) + c) & _U64
    return v - (1 << 64) if v >> 63 else v  # keep v a signed int64 (>> is arithmetic)


def _hash_string(v: int, s: str) -> int:
    raw = s.encode("utf-8")
    v = _hash_update(v, len(raw))
    for ch in raw:
        v = _hash_update(v, ch)
    return v


# --- decoding: a plan per struct, compiled once ---------------------------------------------

_DECODERS: dict[int, Any] = {}


def _decoder(st: StructType):
    fn = _DECODERS.get(id(st))
    if fn is None:
        fn = _compile_decoder(st)
        _DECODERS[id(st)] = fn
    return fn


def _compile_decoder(st: StructType):
    steps: list[tuple] = []
    run: list[Field] = []

    def flush():
        if run:
            fmt = ">" + "".join(PRIMITIVES[f.type][0] for f in run)
            bools = tuple(i for i, f in enumerate(run) if f.type == "boolean")
            steps.append(("scalars", struct.Struct(fmt), tuple(f.name for f in run), bools))
            run.clear()

    for f in st.fields:
        if not f.dims and f.is_primitive and f.type != "string":
            run.append(f)
            continue
        flush()
        if not f.dims:
            steps.append(("string", f.name) if f.type == "string" else ("struct", f.name, st.child(f.type)))
        else:
            elem = None if f.is_primitive else st.child(f.type)
            steps.append(("array", f, elem))

    flush()

    def decode(buf: memoryview, off: int) -> tuple[dict, int]:
        out: dict[str, Any] = {}
        for step in steps:
            kind = step[0]
            if kind == "scalars":
                _, s, names, bools = step
                vals = s.unpack_from(buf, off)
                off += s.size
                for name, v in zip(names, vals):
                    out[name] = v
                for i in bools:
                    out[names[i]] = bool(vals[i])
            elif kind == "string":
                out[step[1]], off = _decode_string(buf, off)
            elif kind == "struct":
                out[step[1]], off = _decoder(step[2])(buf, off)
            else:
                f, elem = step[1], step[2]
                shape = []
                for d in f.dims:
                    n = d if isinstance(d, int) else out.get(d)
                    if not isinstance(n, int) or n < 0:
                        raise DecodeError(f"{st.name}.{f.name}: array size {d} = {n!r}")
                    shape.append(n)
                out[f.name], off = _decode_array(buf, off, f, elem, tuple(shape))
        return out, off

    return decode


def _decode_string(buf: memoryview, off: int) -> tuple[str, int]:
    (n,) = struct.unpack_from(">i", buf, off)
    off += 4
    if n < 1 or off + n > len(buf):
        raise DecodeError(f"string length {n} does not fit the payload")
    raw = bytes(buf[off:off + n])
    if raw[-1] != 0:
        raise DecodeError("string is not NUL-terminated")
    return raw[:-1].decode("utf-8"), off + n


def _decode_array(buf, off, f: Field, elem: StructType | None, shape: tuple[int, ...]):
    count = int(np.prod(shape)) if shape else 1
    if f.is_primitive and f.type != "string":
        size = PRIMITIVES[f.type][2]
        end = off + count * size
        if end > len(buf):
            raise DecodeError(f"{f.name}: {count} elements run past the payload")
        arr = np.frombuffer(buf, dtype=PRIMITIVES[f.type][1], count=count, offset=off)
        arr = arr.astype(arr.dtype.newbyteorder("="))
        if f.type == "boolean":
            arr = arr.astype(bool)
        return arr.reshape(shape), end
    flat = []
    for _ in range(count):
        if elem is None:
            v, off = _decode_string(buf, off)
        else:
            v, off = _decoder(elem)(buf, off)
        flat.append(v)
    return _nest(flat, shape), off


def _nest(flat: list, shape: tuple[int, ...]):
    if len(shape) <= 1:
        return flat
    step = int(np.prod(shape[1:]))
    return [_nest(flat[i * step:(i + 1) * step], shape[1:]) for i in range(shape[0])]


# --- encoding ---------------------------------------------------------------------------------

def _encode_scalar(st: StructType, f: Field, v, out: list[bytes]) -> None:
    if f.type == "string":
        if not isinstance(v, str):
            raise EncodeError(f"{st.name}.{f.name}: expected str, got {type(v).__name__}")
        raw = v.encode("utf-8")
        out.append(struct.pack(">i", len(raw) + 1) + raw + b"\0")
    elif f.is_primitive:
        code = PRIMITIVES[f.type][0]
        try:
            if f.type == "boolean":
                v = 1 if v else 0
            elif code in "fd":
                v = float(v)
            else:
                if isinstance(v, (float, np.floating)) and not float(v).is_integer():
                    raise EncodeError(f"{st.name}.{f.name}: {v!r} is not an integer")
                v = int(v)
            out.append(struct.pack(">" + code, v))
        except struct.error as e:
            raise EncodeError(f"{st.name}.{f.name}: {e}") from None
        except TypeError:
            raise EncodeError(f"{st.name}.{f.name}: {v!r} is not a {f.type}") from None
    else:
        st.child(f.type).encode_fields(v, out)


def _encode_array(st: StructType, f: Field, v, shape: tuple[int, ...], out: list[bytes]) -> None:
    if f.is_primitive and f.type != "string":
        try:
            arr = np.asarray(v)
        except Exception:
            raise EncodeError(f"{st.name}.{f.name}: not an array") from None
        if arr.size == 0 and int(np.prod(shape)) == 0:
            return
        if arr.shape != shape:
            raise EncodeError(f"{st.name}.{f.name}: shape {arr.shape}, the declaration gives {shape}")
        if f.type == "boolean":
            arr = arr.astype(bool)
        out.append(arr.astype(PRIMITIVES[f.type][1]).tobytes())
        return
    flat = _flatten(v, shape, f"{st.name}.{f.name}")
    for item in flat:
        if f.type == "string":
            _encode_scalar(st, Field(f.name, "string"), item, out)
        else:
            st.child(f.type).encode_fields(item, out)


def _flatten(v, shape, where: str) -> list:
    if not shape:
        return [v]
    if not isinstance(v, (list, tuple)) or len(v) != shape[0]:
        n = len(v) if hasattr(v, "__len__") else "?"
        raise EncodeError(f"{where}: {n} elements, the declaration gives {shape[0]}")
    out = []
    for item in v:
        out.extend(_flatten(item, shape[1:], where))
    return out


# --- the LCM declaration parser -----------------------------------------------------------

_TOKEN = re.compile(r"\s*(?:([A-Za-z_][A-Za-z0-9_.]*)|(-?\d+)|(.))")


def parse_lcm(source: str, package: str = "") -> dict[str, StructType]:
    """Parse LCM type declarations (`struct name { type field[dims]; ... }`, `const` members,
    comments, `package`) into StructTypes sharing one registry (nested names resolve there)."""
    text = re.sub(r"//[^\n]*|/\*.*?\*/", " ", source, flags=re.S)
    tokens = [m.group(1) or m.group(2) or m.group(3) for m in _TOKEN.finditer(text) if m.group(0).strip()]
    registry: dict[str, StructType] = {}
    i = 0

    def expect(tok):
        nonlocal i
        if i >= len(tokens) or tokens[i] != tok:
            got = tokens[i] if i < len(tokens) else "end of text"
            raise LcmError(f"LCM declaration: expected '{tok}', got '{got}'")
        i += 1

    while i < len(tokens):
        if tokens[i] == "package":
            package = tokens[i + 1]
            i += 2
            expect(";")
            continue
        expect("struct")
        name = tokens[i]
        i += 1
        expect("{")
        fields: list[Field] = []
        while tokens[i] != "}":
            if tokens[i] == "const":           # constants are not encoded nor hashed
                while tokens[i] != ";":
                    i += 1
                i += 1
                continue
            ftype = tokens[i].split(".")[-1]
            i += 1
            while True:
                fname = tokens[i]
                i += 1
                dims: list[int | str] = []
                while tokens[i] == "[":
                    d = tokens[i + 1]
                    dims.append(int(d) if d.lstrip("-").isdigit() else d)
                    i += 2
                    expect("]")
                fields.append(Field(fname, ftype, tuple(dims)))
                if tokens[i] == ",":
                    i += 1
                    continue
                expect(";")
                break
        i += 1
        if i < len(tokens) and tokens[i] == ";":
            i += 1
        registry[name] = StructType(name, tuple(fields), package, registry)
    return registry


