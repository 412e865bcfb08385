"""The layers, read from the imports (parsed, not imported; imports inside functions count too).

* Flight code (everything in ``companion/`` but ``companion/evaluation/``) never imports the
  evaluation tools, the simulator or the simulator's dependencies: ``pip install .`` flies. The one
  exception is the command line's dispatcher (``cli.py``), which imports an evaluation module only
  inside the branch of its own subcommand (sim, sweep, plot), after checking the ``sim`` extra is
  installed; never at module level.
* The pure core (maths, estimation, contact, control, modes, mission, ``core.py``, ``config/``,
  ``types.py``, ``telemetry.py``)
  imports no asyncio, sockets, clocks, threads or processes, nor the app, the link or the logs:
  it takes time and measurements as arguments and returns commands.
* The pure core does not import the MAVLink codec, anything else of ``companion/io`` or pymavlink
  either (units and encodings are the codec's; pymavlink sets MAVLINK20 in the environment on
  import): its types are ``companion/types.py`` (checked against pymavlink by tests/test_types.py).
* The simulator imports nothing of the companion: tests/test_shim_independence.py.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "companion"
FLIGHT = sorted(p for p in PKG.rglob("*.py") if "evaluation" not in p.relative_to(PKG).parts)
CORE_DIRS = ("maths", "estimation", "contact", "control", "modes", "mission", "config")
CORE = sorted([p for d in CORE_DIRS for p in (PKG / d).rglob("*.py")]
              + [PKG / "core.py", PKG / "types.py", PKG / "telemetry.py"])

NOT_IN_FLIGHT = ("companion.evaluation", "sitl_shim", "pybullet", "matplotlib", "tqdm")
NOT_IN_CORE = ("asyncio", "socket", "select", "selectors", "threading", "time", "datetime", "subprocess",
               "multiprocessing", "signal", "companion.app", "companion.cli", "companion.io.link", "companion.io.runlog")
CODEC = ("pymavlink", "companion.io")


def imports(path: Path) -> set[str]:
    """Every module ``path`` imports, absolute, with each ``from X import y`` also as ``X.y``."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = path.relative_to(ROOT).with_suffix("").parts[:-node.level]
                mod = ".".join(base + ((node.module,) if node.module else ()))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                "import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant):
            found.add(str(node.args[0].value))
    return found


def offending(path: Path, banned: tuple[str, ...]) -> list[str]:
    return sorted(m for m in imports(path) if any(m == b or m.startswith(b + ".") for b in banned))


def rel(p: Path) -> str:
    return p.relative_to(PKG).as_posix()


def test_the_checker_sees_every_form(tmp_path: Path) -> None:
    pkg = tmp_path / "companion" / "modes"
    pkg.mkdir(parents=True)
    src = pkg / "m.py"
    src.write_text("import time\nfrom companion.evaluation import sim\nfrom ..io import codec\n"
                   "def f():\n    import pybullet as p\n    import importlib\n    importlib.import_module('sitl_shim.runner')\n")
    global ROOT
    saved, ROOT = ROOT, tmp_path
    try:
        got = imports(src)
        bad = offending(src, ("companion.evaluation",))
    finally:
        ROOT = saved
    assert {"time", "companion.evaluation.sim", "companion.io.codec", "pybullet", "sitl_shim.runner"} <= got
    assert bad == ["companion.evaluation", "companion.evaluation.sim"]


def test_there_are_modules_to_check() -> None:
    names = {rel(p) for p in CORE}
    assert {"core.py", "modes/manager.py", "estimation/wrench.py", "control/se3.py", "mission/sequencer.py"} <= names
    assert {"app.py", "cli.py", "io/link.py"} <= {rel(p) for p in FLIGHT}


DISPATCHERS = {"cli.py"}


def module_level_imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize("path", FLIGHT, ids=rel)
def test_flight_code_does_not_import_evaluation_or_the_simulator(path: Path) -> None:
    if rel(path) in DISPATCHERS:
        top = [m for m in module_level_imports(path) if any(m == b or m.startswith(b + ".") for b in NOT_IN_FLIGHT)]
        assert not top, f"companion/{rel(path)} imports {top} at module level"
        assert not offending(path, ("sitl_shim", "pybullet", "matplotlib", "tqdm"))
        return
    assert not offending(path, NOT_IN_FLIGHT), f"companion/{rel(path)} imports {offending(path, NOT_IN_FLIGHT)}"


@pytest.mark.parametrize("path", CORE, ids=rel)
def test_pure_core_has_no_io_clock_or_concurrency(path: Path) -> None:
    assert not offending(path, NOT_IN_CORE), f"companion/{rel(path)} imports {offending(path, NOT_IN_CORE)}"


@pytest.mark.parametrize("path", CORE, ids=rel)
def test_pure_core_does_not_import_the_codec(path: Path) -> None:
    bad = offending(path, CODEC)
    assert not bad, f"companion/{rel(path)} imports {bad}"
