"""`botlab emulate`: an emulated MBot (Pico firmware + RPLidar on pseudo-terminals) for `--backend
mbot`. The program is hal's (`hal.emulator.program`: hal may not import behaviors, so it declares
its own flags); this module only wires it.
"""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("emulate", help="an emulated MBot (Pico firmware + RPLidar on pseudo-terminals) for --backend mbot; "
                                       "prints 'pico=PATH lidar=PATH' first")
    from botlab.hal.emulator.program import add_arguments as add_emulate_arguments
    add_emulate_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from botlab.hal.emulator.program import run as run_emulator
    return run_emulator(args)
