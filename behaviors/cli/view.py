"""`botlab view RUN_DIR`: replay a recorded run in the web viewer; and the viewer's part of
`botlab run --view ...` (its flags, the live viewer bound before anything moves, `--view-keep`).

The viewer's errors (a folder that is not a run, a port in use) are `ViewerError`s, which
`main` reports as bad input: one line, exit 2.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .common import BotlabError, port


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="replay a recorded run in the web viewer: timeline, map, tree, blackboard")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (what `botlab run` writes)")
    p.add_argument("--port", type=port, default=8765, help="port (default 8765; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1", help="address (default 127.0.0.1, this machine only)")
    p.set_defaults(func=run)


def _warn_if_open(host: str, command: str) -> None:
    from ..viewer.server import is_loopback
    if not is_loopback(host):
        print(f"botlab {command}: warning: serving on {host}, not loopback: anyone who can reach this "
              "machine can see the run" + (" and pause or stop the robot" if command == "run" else ""), file=sys.stderr)


def add_run_arguments(p) -> None:
    """`--view`, `--view-port`, `--view-host`, `--view-paused`, `--view-keep` on `botlab run`."""
    p.add_argument("--view", action="store_true", help="serve a live web view of the run (docs/viewer.md)")
    p.add_argument("--view-port", type=port, default=8765, metavar="N", help="viewer port (default 8765; 0: any free port)")
    p.add_argument("--view-host", default="127.0.0.1", metavar="HOST",
                   help="viewer address (default 127.0.0.1, this machine only)")
    p.add_argument("--view-paused", action="store_true", help="start paused: open the page, then press Resume")
    p.add_argument("--view-keep", action="store_true", help="after the run, keep serving its replay until Ctrl-C")


def open_live_viewer(args):
    """The LiveViewer of `botlab run --view`, bound before anything moves (ViewerError if not)."""
    from ..viewer.live import LiveViewer
    viewer = LiveViewer(host=args.view_host, port=args.view_port, paused=args.view_paused)
    _warn_if_open(args.view_host, "run")
    print(f"botlab run: viewer at {viewer.url}" + (" (paused: press Resume)" if args.view_paused else ""),
          file=sys.stderr, flush=True)
    return viewer


def keep_serving(viewer, out: Path) -> None:
    """After a live run: serve its replay from the same address until Ctrl-C."""
    from ..viewer.replay import RunReplay
    try:
        replay = RunReplay(out)
    except BotlabError:                       # a ViewerError: main reports it
        viewer.close()
        raise
    viewer.server.set_source(replay, {"replay": True})
    print(f"botlab run: the run ended; its replay is at {viewer.url} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    _serve_until_interrupted(viewer.server)


def _serve_until_interrupted(server) -> None:
    try:
        while server.loop is not None:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.close(drain_s=0.0)


def run(args) -> int:
    """`botlab view RUN_DIR`: serve the recorded run until Ctrl-C."""
    from ..viewer.replay import RunReplay
    from ..viewer.server import ViewerServer
    replay = RunReplay(args.run_dir)                       # a ViewerError: main reports it
    server = ViewerServer(args.host, args.port).start(replay)
    _warn_if_open(args.host, "view")
    info = replay.info()
    print(f"botlab view: {info['mission']} ({info['status']}, {info['last_tick']} ticks, {info['t_end']:.1f} s) "
          f"at {server.url} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    _serve_until_interrupted(server)
    return 0
