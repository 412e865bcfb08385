"""The shim shares no code with the companion for anything it checks (issue 11).

Every module of ``sitl_shim/`` is parsed (not imported) and may import nothing from
``companion``: a codec, thrust mapping, rotation or allocation shared by both sides would make a
convention error cancel out. The scenario and vehicle file formats both sides read live in the
neutral ``scenario_schema`` package, which imports nothing of either side.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SHIM = Path(__file__).resolve().parents[1] / "sitl_shim"
ALLOWED: set[str] = set()
MODULES = sorted(SHIM.rglob("*.py"))


def companion_imports(path: Path) -> list[str]:
    """Every ``companion`` module imported anywhere in ``path`` (also inside functions)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] == "companion"]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] == "companion":
                if node.module == "companion":  # from companion import x: x is a module
                    found += [f"companion.{a.name}" for a in node.names]
                else:
                    found.append(node.module)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                "import_module", "__import__"):
            for arg in node.args[:1]:
                if isinstance(arg, ast.Constant) and str(arg.value).split(".")[0] == "companion":
                    found.append(str(arg.value))
    return found


def test_the_checker_sees_every_form(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("import companion.io.codec\nfrom companion.maths import rotations\nfrom companion.maths.vehicle import x\n"
                   "def f():\n    from companion.config import Vehicle\n    import importlib\n"
                   "    importlib.import_module('companion.io.mavlink_ext')\n")
    assert companion_imports(src) == ["companion.io.codec", "companion.maths", "companion.maths.vehicle",
                                      "companion.config", "companion.io.mavlink_ext"]


def test_there_are_modules_to_check() -> None:
    names = {p.relative_to(SHIM).as_posix() for p in MODULES}
    assert {"fc/endpoint.py", "runner.py", "physics/sensors.py", "physics/world.py", "fc/wire.py"} <= names


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.relative_to(SHIM).as_posix())
def test_shim_module_imports_nothing_from_the_companion(path: Path) -> None:
    bad = [m for m in companion_imports(path) if m not in ALLOWED]
    assert not bad, f"sitl_shim/{path.relative_to(SHIM).as_posix()} imports {bad} from the companion"


def test_the_schema_package_is_neutral() -> None:
    schema = Path(__file__).resolve().parents[1] / "scenario_schema"
    mods = sorted(schema.glob("*.py"))
    assert mods
    for path in mods:
        assert not companion_imports(path), f"{path} imports the companion"
        tree = ast.parse(path.read_text())
        shim = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("sitl_shim")]
        assert not shim, f"{path} imports the simulator"
