"""Reading a world's text files within bounds: a regular file, of at most `MAX_BYTES`, in UTF-8;
each way it is not one a `WorldError` naming the file (and, for a byte that is not UTF-8, its
line and column)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import WorldError

#: The largest world or `.map` file read [bytes] (the course's 800 x 800 maps are ~2.6 MB).
MAX_BYTES = 20_000_000


def read_text(path: str | Path, what: str = "world file", max_bytes: int = MAX_BYTES) -> str:
    """The file's text, or a WorldError that says why not."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise WorldError(f"{path}: no such {what}") from None
    except OSError as e:
        raise WorldError(f"{path}: cannot read: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise WorldError(f"{path}: not a regular file")
    if st.st_size > max_bytes:
        raise WorldError(f"{path}: {st.st_size} bytes, more than the {max_bytes} a {what} may have")
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as e:
        raise WorldError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise WorldError(f"{path}:{line}:{col}: byte 0x{data[e.start]:02x} is not UTF-8 (save the file as UTF-8)") from None
