"""The import rules of DESIGN.md hold: checked by import-linter's contracts in pyproject.toml.

The packages import as one namespace, `botlab.*`, mapped onto the top-level folders (setup.py).
import-linter (grimp) reads a root package from its folder, and `botlab/` holds only the
namespace's `__init__.py`, so the contracts are checked on the tree as the wheel lays it out:
the folders' Python files copied under one `botlab/`.
"""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The folders mapped to botlab.<folder>, as setup.py lists them.
ROOTS = next(ast.literal_eval(node.value) for node in ast.parse((ROOT / "setup.py").read_text()).body
             if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "ROOTS")


def namespace_tree(dest: Path) -> Path:
    """`dest/botlab/`: botlab/__init__.py and each folder of ROOTS as `botlab/<folder>/`, Python
    files only. Returns `dest`."""
    def ignore(folder, names):
        return [n for n in names if n == "__pycache__" or (Path(folder, n).is_file() and not n.endswith(".py"))]
    shutil.copytree(ROOT / "botlab", dest / "botlab", ignore=ignore)
    for folder in ROOTS:
        shutil.copytree(ROOT / folder, dest / "botlab" / folder, ignore=ignore)
    return dest


def test_import_contracts_are_kept(tmp_path):
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    tree = namespace_tree(tmp_path)
    result = subprocess.run([exe, "--no-cache", str(ROOT / "pyproject.toml")], cwd=tree, capture_output=True,
                            text=True, env={k: v for k, v in __import__("os").environ.items() if k != "PYTHONPATH"})
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Contracts: 6 kept, 0 broken" in result.stdout


def test_plugins_and_messages_import_without_simulator_or_serial():
    code = ("import sys, botlab.hal.messages, botlab.plugins.control; "
            "bad = [m for m in ('pymunk', 'botlab.sim2d', 'serial', 'cv2') if m in sys.modules]; "
            "print(','.join(bad)); sys.exit(1 if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, f"importing botlab.hal.messages pulled in: {result.stdout} {result.stderr}"


def test_nothing_of_ours_at_the_top_level(tmp_path):
    """Installed (editable here), the packages are botlab.*; `import hal` finds nothing."""
    code = ("import importlib.util as u, botlab.hal, botlab.behaviors, botlab.plugins, botlab.sim2d, botlab.missions; "
            "print([m for m in ('hal', 'behaviors', 'plugins', 'sim2d', 'missions') if u.find_spec(m)])")
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_the_codemod_has_nothing_left_to_rewrite():
    """Code merged from a branch written before the namespace still says `import hal`:
    `python3 tools/namespace_codemod.py` converts it (this test names what is left)."""
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "namespace_codemod.py"), "--check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_code_passes_pyflakes_rules():
    # ruff's F rules (undefined names, unused imports and variables, redefinitions) and syntax
    # errors, over the packages, the tests and the tools: a name that does not exist fails here,
    # not in the one branch a user hits.
    exe = shutil.which("ruff") or str(Path(sys.executable).parent / "ruff")
    result = subprocess.run([exe, "check", "--no-cache", "--select", "F,E9", "--output-format", "concise",
                             "hal", "behaviors", "plugins", "sim2d", "botlab", "tests", "tools"],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


#: mypy's cache kept between runs (beside pytest's own): the third-party stubs are then read, not
#: checked again; botlab's modules are re-checked whenever their content changes (mypy hashes them).
MYPY_CACHE = ROOT / ".pytest_cache" / "mypy"


def test_the_packages_type_check(tmp_path):
    """mypy over the botlab package as the wheel lays it out, with [tool.mypy] of pyproject.toml
    (lenient: the bodies of unannotated functions are not checked yet): zero errors."""
    tree = namespace_tree(tmp_path / "tree")
    result = subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"),
                             "--cache-dir", str(MYPY_CACHE), "--no-color-output", "-p", "botlab"],
                            cwd=tree, capture_output=True, text=True,
                            env={k: v for k, v in __import__("os").environ.items() if k not in ("PYTHONPATH", "MYPYPATH")})
    assert result.returncode == 0, result.stdout + result.stderr


#: Import cycles among botlab's modules that are known and accepted (none: the registry <->
#: builtin one went when the node specs moved beside their classes).
KNOWN_CYCLES: list[set[str]] = []

_CYCLES = r'''
import json, sys
sys.path.insert(0, ".")
import grimp

graph = grimp.build_graph("botlab")
mods = sorted(m for m in graph.modules if m.startswith("botlab."))
edges = {m: sorted(d for d in graph.find_modules_directly_imported_by(m) if d in mods and d != m) for m in mods}
# Tarjan's strongly connected components: each one of more than one module is a cycle.
index, low, stack, on, cycles = {}, {}, [], set(), []
sys.setrecursionlimit(10000)

def visit(v):
    index[v] = low[v] = len(index)
    stack.append(v)
    on.add(v)
    for w in edges[v]:
        if w not in index:
            visit(w)
            low[v] = min(low[v], low[w])
        elif w in on:
            low[v] = min(low[v], index[w])
    if low[v] == index[v]:
        comp = []
        while True:
            w = stack.pop()
            on.discard(w)
            comp.append(w)
            if w == v:
                break
        if len(comp) > 1:
            cycles.append({"modules": sorted(comp),
                           "imports": [f"{a} -> {b}" for a in sorted(comp) for b in edges[a] if b in comp]})

for m in mods:
    if m not in index:
        visit(m)
print(json.dumps(cycles))
'''


def test_no_import_cycle_in_the_packages(tmp_path):
    """No circle of imports among botlab's modules (imports inside functions count: grimp reads
    them all), above all none through the command line: behaviors.cli imports the core, the core
    never imports behaviors.cli."""
    import json
    tree = namespace_tree(tmp_path)
    result = subprocess.run([sys.executable, "-c", _CYCLES], cwd=tree, capture_output=True, text=True,
                            env={k: v for k, v in __import__("os").environ.items() if k != "PYTHONPATH"})
    assert result.returncode == 0, result.stderr
    cycles = json.loads(result.stdout)
    unknown = [c for c in cycles if set(c["modules"]) not in KNOWN_CYCLES]
    assert unknown == [], "\n".join(" | ".join(c["imports"]) for c in unknown)
