"""The output folder of a batch: `batch.json`, `results.jsonl` and `episodes/ID/`.

    batch.json        what the batch is (event, mission and its SHA-256, fixed overrides) and
                      what it has covered (worlds, seeds, sweep keys, the commands run)
    results.jsonl     one JSON object per finished episode, appended as each one finishes
    episodes/ID/      summary.json, topdown.png, map.png, trace.jsonl.gz and view/ (failures) of episode ID

Crash safety: an episode's files are written first (each to a temporary name, then renamed),
then its line is appended with a single `write` on a file opened with O_APPEND and synced, so
the table holds whole lines of finished episodes. A SIGKILL in the middle of a write can leave
a torn last line (no newline, or not JSON): `ResultsTable.load` drops it and cuts the file
back to the last whole line, so the next append starts clean. An id seen twice keeps its first
line. One batch writes a folder at a time (an exclusive `flock` on `DIR/.lock`, released by
the kernel however the process ends).
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
from typing import IO

from ..errors import BotlabError

RESULTS = "results.jsonl"
#: Where garbled lines of results.jsonl are moved to (with their line numbers).
GARBLED = "results.garbled"
BATCH = "batch.json"
EPISODES = "episodes"
#: Fields of batch.json that must match for a re-run to resume the batch.
IDENTITY = ("event", "event_sha256", "mission_sha256", "overrides")


class TableError(BotlabError):
    """An output folder that cannot be used (another batch's, or locked); exit status 2."""


def read_results(out: str | Path) -> list[dict]:
    """Every whole result line of a batch folder, first occurrence of each id, in file order
    (read only: a torn last line is skipped, not cut)."""
    path = Path(out) / RESULTS
    if not path.exists():
        return []
    results, _, _ = _parse(path.read_bytes())
    return results


def _parse(data: bytes) -> tuple[list[dict], int, int]:
    """(results, bytes of whole lines, bad lines skipped)."""
    results, seen, good_end, bad = [], set(), 0, 0
    pos = 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:                       # torn last line: no newline
            break
        line = data[pos:nl]
        pos = nl + 1
        try:
            item = json.loads(line)
        except ValueError:
            if pos >= len(data):         # torn last line with a newline? impossible, but safe
                break
            bad += 1
            good_end = pos
            continue
        good_end = pos
        if isinstance(item, dict) and item.get("id") not in seen:
            seen.add(item.get("id"))
            results.append(item)
    return results, good_end, bad


class ResultsTable:
    """A batch folder opened for writing (see the module docstring). Use as a context manager."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.path = self.out / RESULTS
        self._fd: int | None = None
        self._lock: IO | None = None
        self.dropped_torn = 0
        self.skipped_bad = 0

    def __enter__(self) -> "ResultsTable":
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock = open(self.out / ".lock", "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise TableError(f"{self.out}: another botlab compete is writing this folder") from None
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    # --- batch.json -----------------------------------------------------------------------
    def check_batch(self, identity: dict) -> dict | None:
        """Raise TableError if the folder holds another batch; return its batch.json (or None)."""
        path = self.out / BATCH
        if not path.exists():
            if self.path.exists() and self.path.stat().st_size:
                raise TableError(f"{self.out}: has {RESULTS} but no {BATCH}; not a botlab compete folder")
            return None
        old = json.loads(path.read_text())
        differ = [k for k in IDENTITY if old.get(k) != identity.get(k)]
        if differ:
            lines = [f"  {k}: this folder has {old.get(k)!r}, this command {identity.get(k)!r}" for k in differ]
            raise TableError(f"{self.out} holds another batch (it resumes only the same event file, mission file "
                             f"and --set overrides; worlds, seeds and sweep values may grow):\n" + "\n".join(lines)
                             + "\n  use another --out")
        return old

    def write_batch(self, batch: dict) -> None:
        _atomic_write(self.out / BATCH, (json.dumps(batch, indent=2, sort_keys=True) + "\n").encode())

    # --- results.jsonl ----------------------------------------------------------------------
    def load(self) -> dict[str, dict]:
        """The finished results by id; a torn last line is dropped and cut off the file; a
        garbled line in the middle (not JSON) is moved, with its line number, to
        results.garbled, so the table holds whole results only and that episode runs again."""
        if not self.path.exists():
            return {}
        data = self.path.read_bytes()
        results, good_end, bad = _parse(data)
        self.skipped_bad = bad
        if bad:
            kept, garbled = [], []
            for number, line in enumerate(data[:good_end].split(b"\n")[:-1], 1):
                try:
                    json.loads(line)
                    kept.append(line)
                except ValueError:
                    garbled.append(b"%d: " % number + line)
            with open(self.out / GARBLED, "ab") as f:
                f.write(b"\n".join(garbled) + b"\n")
            _atomic_write(self.path, b"".join(k + b"\n" for k in kept) + data[good_end:])
            data = self.path.read_bytes()
            results, good_end, _ = _parse(data)
        if good_end < len(data):
            self.dropped_torn = 1
            with open(self.path, "r+b") as f:
                f.truncate(good_end)
                f.flush()
                os.fsync(f.fileno())
        return {r["id"]: r for r in results}

    def append(self, result: dict) -> None:
        """Write the episode's files, then its line (one write, synced). `result["files"]`
        (name -> bytes) is replaced by the files' paths relative to the folder."""
        files = result.pop("files", None) or {}
        folder = self.out / EPISODES / result["id"]
        if files:
            folder.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)     # view/ of a kept trace
            _atomic_write(folder / name, data)
        result["files"] = {name: f"{EPISODES}/{result['id']}/{name}" for name in files}
        line = (json.dumps(result, sort_keys=True, separators=(",", ":"), default=str) + "\n").encode()
        if self._fd is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        view = memoryview(line)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
