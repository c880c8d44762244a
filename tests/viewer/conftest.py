"""Fixtures of the viewer's tests: a recorded run, botlab commands in the background, and a
headless Chromium driven by Playwright (skipped, with the reason, where there is none)."""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MAZE = ROOT / "missions" / "maze_explore.yaml"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def find_chromium() -> str | None:
    """The system's Chromium (BOTLAB_CHROMIUM, else chromium on PATH, else /usr/bin/chromium)."""
    for candidate in (os.environ.get("BOTLAB_CHROMIUM"), shutil.which("chromium"), shutil.which("chromium-browser"),
                      "/usr/bin/chromium"):
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return candidate
    return None


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory) -> Path:
    """A short maze exploration (10 s of sim time: maps, plans, a failed re-plan), recorded."""
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    out = tmp_path_factory.mktemp("viewer") / "maze"
    run_mission(load_mission(MAZE), out, timeout=10.0, view=False)
    return out


@pytest.fixture
def shots(tmp_path) -> Path:
    """Where screenshots go: $BOTLAB_SCREENSHOTS (kept for people to look at), else tmp."""
    folder = Path(os.environ.get("BOTLAB_SCREENSHOTS") or tmp_path / "shots")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class Background:
    """A botlab command in the background; its stderr read on a thread, so it never blocks."""

    def __init__(self, *args: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "botlab.behaviors.cli", *args], cwd=ROOT, text=True,
                                     stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.lines: queue.Queue = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stderr:
            self.stderr.append(line)
            self.lines.put(line)

    def url(self, timeout: float = 30.0) -> str:
        """The viewer's address, from the command's first lines."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            m = re.search(r"(http://[^\s]+/)", line)
            if m:
                return m.group(1)
        raise AssertionError(f"no viewer address from botlab; stderr:\n{''.join(self.stderr)}")

    def wait(self, timeout: float = 30.0) -> int:
        return self.proc.wait(timeout=timeout)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        if self.proc.stdout:
            self.proc.stdout.close()


@pytest.fixture
def background():
    """Start botlab commands in the background; each is stopped at teardown."""
    started: list[Background] = []

    def start(*args: str) -> Background:
        b = Background(*args)
        started.append(b)
        return b

    yield start
    for b in started:
        b.stop()


@pytest.fixture(scope="session")
def browser():
    """A headless Chromium (fresh profile) for the session, closed at its end."""
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("no Chromium found (install Debian's chromium, or set BOTLAB_CHROMIUM to its path)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed (pip install -e '.[dev]')")
    profile = tempfile.mkdtemp(prefix="botlab-chromium-")
    with sync_api.sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(profile, executable_path=chromium, headless=True,
                                                        args=CHROMIUM_FLAGS, viewport={"width": 1400, "height": 900})
        context.set_default_timeout(20000)
        try:
            yield context
        finally:
            context.close()
            shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture
def page(browser):
    """A new page (tab), closed at teardown; `page.errors` collects the page's script errors."""
    pg = browser.new_page()
    pg.errors = []
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    try:
        yield pg
    finally:
        pg.close()
