"""Size figures of the flight code (issue 13's targets): modules over 400 lines, functions over 60 lines.

Not a pytest test. Complexity comes from ruff (C901, ``make lint``); this counts lines with the ast.

    python tests/code_metrics.py [--all]      # --all: also evaluation and the shim
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULE_MAX = 400
FUNCTION_MAX = 60


def flight_modules(all_code: bool) -> list[Path]:
    mods = sorted((ROOT / "companion").rglob("*.py"))
    if not all_code:
        mods = [m for m in mods if "evaluation" not in m.relative_to(ROOT).parts]
    else:
        mods += sorted((ROOT / "sitl_shim").rglob("*.py")) + sorted((ROOT / "scenario_schema").rglob("*.py"))
    return mods


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--all", action="store_true")
    a = ap.parse_args()
    big_mods, big_funcs = [], []
    for m in flight_modules(a.all):
        text = m.read_text()
        n = len(text.splitlines())
        rel = m.relative_to(ROOT).as_posix()
        if n > MODULE_MAX:
            big_mods.append((n, rel))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > FUNCTION_MAX:
                    big_funcs.append((length, f"{rel}:{node.lineno} {node.name}"))
    print(f"modules over {MODULE_MAX} lines: {len(big_mods)}")
    for n, r in sorted(big_mods, reverse=True):
        print(f"  {n:5d}  {r}")
    print(f"functions over {FUNCTION_MAX} lines: {len(big_funcs)}")
    for n, r in sorted(big_funcs, reverse=True):
        print(f"  {n:5d}  {r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
