"""Ground-truth log: true state and per-obstacle contact force/point at physics rate.

Format (crash-safe, append-only): ``groundtruth.json`` describes the columns, the rate,
the obstacles and their true geometry (written at start); ``groundtruth.f64`` holds rows
of little-endian float64, appended in chunks and flushed at least every ``flush_rows``
rows and on close. A run killed mid-way keeps every flushed row; the reader drops a
trailing partial row. Read with :func:`read_groundtruth`.
"""

from __future__ import annotations

import json
import math
from array import array
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from scenario_schema import Scenario, Vehicle

GT_DATA = "groundtruth.f64"
GT_META = "groundtruth.json"


def state_columns(n_rotors: int, obstacles: Iterable[str]) -> list[str]:
    cols = ["t_s", "p_n", "p_e", "p_d", "v_n", "v_e", "v_d", "q_w", "q_x", "q_y", "q_z",
            "omega_x", "omega_y", "omega_z", "acc_n", "acc_e", "acc_d"]
    cols += [f"rotor{i}_rad_s" for i in range(n_rotors)]
    cols += ["fc_main_mode", "fc_sub_mode", "armed", "wind_n", "wind_e", "wind_d",
             "f_contact_x", "f_contact_y", "f_contact_z", "m_contact_x", "m_contact_y", "m_contact_z",
             "f_ext_x", "f_ext_y", "f_ext_z", "m_ext_x", "m_ext_y", "m_ext_z"]
    for name in obstacles:
        cols += [f"{name}.in_contact", f"{name}.f_n", f"{name}.f_e", f"{name}.f_d",
                 f"{name}.r_n", f"{name}.r_e", f"{name}.r_d"]
    return cols


def obstacle_geometry(scenario: Scenario) -> list[dict[str, Any]]:
    """True obstacle geometry in NED, for metrics (wall faces as centre, length axis and normal)."""
    out: list[dict[str, Any]] = [{"name": "floor", "kind": "floor", "z_m": 0.0}]
    for w in scenario.world.walls:
        ax = (math.cos(w.yaw_rad), math.sin(w.yaw_rad))
        out.append({"name": w.name, "kind": "wall", "center_ned_m": [w.position_m[0], w.position_m[1], -w.height_m / 2],
                    "yaw_deg": math.degrees(w.yaw_rad), "axis_ned": [ax[0], ax[1], 0.0],
                    "normal_ned": [-ax[1], ax[0], 0.0], "length_m": w.length_m, "height_m": w.height_m,
                    "thickness_m": w.thickness_m})
    for c in scenario.world.cylinders:
        out.append({"name": c.name, "kind": "cylinder", "center_ned_m": list(c.position_m), "radius_m": c.radius_m,
                    "length_m": c.length_m, "axis": c.axis, "yaw_deg": math.degrees(c.yaw_rad)})
    for q in scenario.world.pushes:
        out.append({"name": q.name, "kind": "push", "force_ned_n": list(q.force_ned_n), "start_s": q.start_s,
                    "duration_s": q.duration_s, "rise_s": q.rise_s, "point_frd_m": list(q.point_frd_m)})
    return out


class GroundTruthLog:
    def __init__(self, out_dir: Path, scenario: Scenario, vehicle: Vehicle, obstacles: list[str],
                 physics_hz: int, flush_rows: int = 1000) -> None:
        out_dir.mkdir(parents=True, exist_ok=True)
        self.columns = state_columns(len(vehicle.rotors), obstacles)
        self.ncols = len(self.columns)
        meta = {"format": "float64 little-endian rows", "columns": self.columns, "physics_hz": physics_hz,
                "obstacles": obstacle_geometry(scenario), "scenario": scenario.name, "vehicle": vehicle.name,
                "frames": "world NED, body FRD; contact force is on the vehicle; r is the contact point",
                "wrench": "f_contact/m_contact: sum of pybullet's contact-point reports (FRD, about the CoM); "
                          "f_ext/m_ext: external wrench actually applied (contacts + test wrench), from the "
                          "motion of the body: what an IMU-based estimator should recover"}
        (out_dir / GT_META).write_text(json.dumps(meta, indent=1))
        self._f = open(out_dir / GT_DATA, "wb")
        self._buf = array("d")
        self._flush_len = flush_rows * self.ncols

    def append(self, row: Iterable[float]) -> None:
        n0 = len(self._buf)
        self._buf.extend(row)
        if len(self._buf) - n0 != self.ncols:
            raise ValueError(f"ground-truth row has {len(self._buf) - n0} values, expected {self.ncols}")
        if len(self._buf) >= self._flush_len:
            self.flush()

    def flush(self) -> None:
        if self._buf:
            self._f.write(self._buf.tobytes())
            self._buf = array("d")
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self.flush()
            self._f.close()

    def __enter__(self) -> "GroundTruthLog":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class GroundTruth:
    """Loaded ground truth: ``gt["p_n"]`` is a column, ``gt.meta`` the header."""

    def __init__(self, data: np.ndarray, meta: dict[str, Any]) -> None:
        self.data = data
        self.meta = meta
        self.index = {c: i for i, c in enumerate(meta["columns"])}

    def __getitem__(self, col: str) -> np.ndarray:
        return self.data[:, self.index[col]]

    def cols(self, *names: str) -> np.ndarray:
        return self.data[:, [self.index[n] for n in names]]

    def __len__(self) -> int:
        return self.data.shape[0]

    @property
    def obstacles(self) -> list[dict[str, Any]]:
        return self.meta["obstacles"]


def read_groundtruth(run_dir: Path) -> GroundTruth:
    meta = json.loads((run_dir / GT_META).read_text())
    raw = np.fromfile(run_dir / GT_DATA, dtype="<f8")
    n = len(meta["columns"])
    rows = raw.size // n
    return GroundTruth(raw[: rows * n].reshape(rows, n), meta)
