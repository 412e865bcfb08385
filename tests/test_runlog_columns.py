"""ticks.csv: every TickDiag field is logged, every column name carries its frame and unit, and the
README's table lists exactly the columns written."""

from __future__ import annotations

import csv
import dataclasses
import re
from pathlib import Path

from companion.core import TickDiag
from companion.io.runlog import TICK_COLUMNS, TICK_VECTORS, RunLog

ROOT = Path(__file__).resolve().parents[1]
UNITLESS = {"phase", "segment_index", "watchdog", "mode", "det_stat_f", "det_stat_m", "in_contact", "est_source",
            "thrust_norm"}

VECTOR_FIELDS = {"ref_p_ned": "ref_p", "ref_v_ned": "ref_v", "meas_p_ned": "meas_p", "meas_v_ned": "meas_v",
                 "cmd_q_ned_frd": "cmd_q", "f_ext_frd": "f_ext", "m_ext_frd": "m_ext", "f_raw_frd": "f_raw",
                 "m_raw_frd": "m_raw", "dist_ned": "dist"}


def _diag() -> TickDiag:
    d = TickDiag(1.234, "MISSION")
    for i, f in enumerate(dataclasses.fields(TickDiag)[2:]):
        cur = getattr(d, f.name)
        if f.name == "cmd_q_ned_frd":
            v = (1.0, 0.1, 0.2, 0.3)
        elif f.name.endswith(("_ned", "_frd")):
            v = (i + 0.1, i + 0.2, i + 0.3)
        elif f.name == "in_contact":
            v = True
        elif f.name == "segment_index":
            v = 7
        elif isinstance(cur, str):
            v = f"s{i}"
        else:
            v = i + 0.5
        setattr(d, f.name, v)
    return d


def test_every_tickdiag_field_is_logged(tmp_path: Path) -> None:
    d = _diag()
    with RunLog(tmp_path) as log:
        log.tick(d, 12.5)
    with open(tmp_path / "ticks.csv") as f:
        (row,) = list(csv.DictReader(f))
    assert list(row) == TICK_COLUMNS and len(set(TICK_COLUMNS)) == len(TICK_COLUMNS)
    assert all(v != "" for v in row.values()), {k for k, v in row.items() if v == ""}  # nothing left unwritten
    for f in dataclasses.fields(TickDiag):
        v = getattr(d, f.name)
        if isinstance(v, tuple):
            key = VECTOR_FIELDS[f.name]
            assert [float(row[c]) for c in TICK_VECTORS[key]] == list(v), f.name
        elif isinstance(v, bool):
            assert row[f.name] == "1"
        elif isinstance(v, str):
            assert row[f.name] == v, f.name
        else:
            assert float(row[f.name]) == v, f.name
    assert float(row["tick_wall_us"]) == 12.5


def test_column_names_carry_frame_and_unit() -> None:
    for c in TICK_COLUMNS:
        if c in UNITLESS:
            continue
        assert re.search(r"_(s|m|m_s|rad|n|nm|us)$", c) or re.search(r"_q_ned_frd_[wxyz]$", c), c
        if c.startswith(("ref_p", "ref_v", "meas_", "f_", "m_", "cmd_q")):
            assert "_ned" in c or "_frd" in c, c


def test_readme_lists_every_column() -> None:
    text = (ROOT / "README.md").read_text()
    listed = re.findall(r"^\| `([a-z_{},]+)` \|", text, re.M)
    expanded: list[str] = []
    for name in listed:
        m = re.fullmatch(r"([a-z_]*)\{([a-z,]+)\}([a-z_]*)", name)
        expanded += [m.group(1) + a + m.group(3) for a in m.group(2).split(",")] if m else [name]
    assert expanded == TICK_COLUMNS
