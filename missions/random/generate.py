"""Generate the randomized evaluation campaign of issue 14 (the YAML files are committed; rerun after a change).

    python missions/random/generate.py            # rewrites missions/random/{s1,s2,s3,s4,vehicles}/ and missions/
                                                  # suites/random.yaml, random_holdout.yaml, random_holdout{3,4}.yaml

Four campaigns from four campaign seeds (``random.Random(seed)``, Python's Mersenne Twister, so the
files are the same on every machine and Python 3 version): seed 1 (``s1/``, the suite
``missions/suites/random.yaml``, used for tuning) and seed 2 (``s2/``, ``random_holdout.yaml``, kept out of
all tuning: it checks that the first did not overfit), and seed 3 (``s3/``, ``random_holdout3.yaml``, drawn in
session 16 once seed 2's false-positive runs had been read to find their mechanisms: a hold-out nobody has looked
into), and seed 4 (``s4/``, ``random_holdout4.yaml``, drawn in session 21 once seeds 2 and 3 had both been
looked into). N_SCENARIOS scenarios each, every one flown by the
contact and the baseline controller (``controller: both``) with scenario seed 1. Files are named
``r<NNN>_<obstacle>_<vehicle>.yaml``.

Distribution (each scenario drawn independently, in this order; U(a, b) uniform, "choice" uniform
over the options unless weights are given):

- vehicle: choice over every vehicle file config/{x8_coaxial,quad_x,octo_x,px4_sih_quadx,small_quad}.yaml.
- obstacle (OBSTACLE_WEIGHTS): ``wall`` 0.40 (a straight finite wall), ``pole`` 0.15 (a thin vertical
  cylinder), ``corner`` 0.15 (a concave corner: two walls at 90 deg), ``twowalls`` 0.15 (two walls in
  sequence along the path), ``branch`` 0.15 (a horizontal cylinder across the path at flight altitude).
- approach speed v: U(0.3, 3.0) m/s, rounded to 0.01 (the speed of every waypoint, = params.speed_m_s).
- incidence theta (path direction vs the inward normal of the face hit first): U(0, 75) deg, rounded to
  0.1 (walls, corner, two walls, branch; the pole has no face: 0).
- wall yaw: U(0, 360) deg, rounded to 0.1: the whole scene (path, obstacles, goal, vehicle yaw) is built
  in a wall frame and rotated about the start so that the (first) wall's length axis has this world
  yaw; no axis is special.
- vehicle yaw relative to the path: U(0, 90) deg, rounded to 0.1 (the cages are square: 0 a face leads,
  45 a corner).
- side of the nearer wall end (wall frame -y / +y, i.e. which way SLIDE goes): choice L / R; the path
  heads toward that side at theta > 0 and the final waypoint lies on it (SLIDE goes toward the goal).
- nearer wall end: U(0.5, 3.0) m along the wall from the point where the path crosses the face
  (raised where needed so that the leading cage point touches the face at least 0.15 m inside the end,
  the corner's second wall clears the approaching cage by 0.3 m); params.near_end_m is the value used.
- pole: radius U(0.05, 0.15) m, rounded to 0.005, hit at a lateral offset U(-0.95, 0.95) x the cage's
  half-width across the path (anywhere across the cage's leading side; params.offset_m), goal straight
  behind it.
- corner: the second wall runs back toward the start from the first wall's nearer end, length
  U(1.5, 3.0) m, and closes the corner; the goal lies behind the corner (beyond the first wall, 1 m past
  the second wall's outer face), so SLIDE runs into the corner.
- two walls: the second wall parallel to the first, its face U(2.5, 4.0) m + the cage's diagonal beyond the
  first wall's back; waypoint 1 in the middle of the gap on the path line, the final waypoint 2.5 m beyond
  the second wall and U(1, 3) m farther toward the nearer-end side than waypoint 1; the second wall blocks
  the leg from waypoint 1 (and from the first wall's end) to the goal, its nearer end U(0.5, 3.0) m
  beyond that leg's crossing on the goal's side: a staircase, two contacts, both slides the same way.
- branch: radius U(0.05, 0.15) m, length U(6, 10) m, its axis across the path (yaw = the wall yaw, the
  incidence as for a wall), centred on the path within U(-1, 1) m, its axis at the flight altitude +
  U(-0.8, 0.8) x the cage's half-height (it hits the cage's face); mission ``end: hold`` and success
  ``safe`` (passing it is not required, and a completed run ends airborne too).
- wind (``sim.wind``): mean speed U(0, 3) m/s toward a direction U(0, 360) deg (horizontal), gusts
  (Ornstein-Uhlenbeck per axis, tau 2 s) std U(0, 1.0) m/s; both rounded to 0.01.
- ESC telemetry (``sim.esc_telemetry``): choice full / 10hz / off.
- stream rates: choice ``default`` (the companion's own requests) / ``px4`` (the suite entry's
  ``companion_config: ../../config/streams/px4_default_rates.yaml``: PX4's onboard-link defaults, HIGHRES_IMU 50 Hz).
- IMU noise (``sim.sensors.imu.scale``): U(1, 2), rounded to 0.01.
- accelerometer range: +-16 g (``sim.sensors.imu.accel_range_m_s2: 156.9``) with probability 1/3,
  else unclipped (params.accel_range_g 16 or 0).
- cage: ``compliant`` with probability 1/3 (the vehicle file's copy in ``vehicles/<name>_compliant.yaml``
  with ``cage.contact_stiffness_n_m`` k = m (pi / 0.01 s)^2, a ~10 ms contact, and
  ``contact_damping_n_s_m`` 2 zeta sqrt(k m) with zeta 0.1), else ``rigid`` (the config/ file itself).

Surfaces: every wall and cylinder has friction 0.4 and restitution 0.1 (as the other generators).

Geometry (in the wall frame: x into the wall, y along it; the crossing of the path and the face at
(x_face, 0)): the vehicle starts landed, takes off to 1.5 m and flies straight along the path at v; the
CoM flies x_run = max(3.6 m, v^2 / (2 a) + 2 m + 0.5 s * v) (a = mission.max_accel_m_s2 = 2.0) before
the leading cage point (the cage's size from the vehicle file) touches the obstacle, so the reference
holds the speed for >= 2 m before the impact (missions/contact/generate.py's and
missions/mission/generate.py's rule). Walls are 3 m high, 0.2 m thick; a wall's far end extends
2 m + the cage's half-diagonal + the contact's lateral offset beyond the crossing. Walls and corners:
waypoint 1 on the path line max(3.5 m + the cage half-size, (0.2 m + half-diagonal + 0.3 m) / cos theta)
beyond the crossing (the cage clear of the wall's back); a single wall's final waypoint is that point,
with a dogleg (a second waypoint 1 m toward the nearer end) where it would lie less than 1 m toward it,
as missions/mission/generate.py does at theta = 0 (SLIDE goes toward the final waypoint:
companion/modes/manager.py). Pole and branch: the final waypoint 3.5 m + the cage half-size beyond the
obstacle along the path. The wall yaw in a file is given mod 180 (a wall is symmetric). Then the scene is translated so that the start is at
(0, 0) and rotated by the wall yaw. Every scenario is checked: ``companion.config.load_scenario`` (the
cage at the start and every waypoint clear of the obstacles) and here the start's cage at least 0.3 m
from every obstacle and the approach (start to first touch) at least 0.2 m from every obstacle but
the one hit; a draw that fails is drawn again (never happened for the committed seeds; counted).

Time limit: the expected first touch (14 s PX4-like start + v / a + the run at v) + 40 s + (the path
length after the impact + the distance along the first obstacle from the contact to its nearer end) /
min(v, 1 m/s) (SLIDE is slower than a fast approach), + 30 s per further obstacle to get around (corner: 1,
two walls: 1), rounded up.

Success per suite entry: ``report`` (report.json's success: mission completed, tilt <= 45 deg, no floor
contact) for wall, pole, corner and two walls; ``safe`` for the branch. Params per entry: family
(random), obstacle, vehicle, speed_m_s, incidence_deg, wall_yaw_deg, vehicle_yaw_deg, side, near_end_m
(walls; 0 otherwise), radius_m (cylinders; 0 otherwise), offset_m (pole; 0 otherwise), wind_m_s,
wind_dir_deg, gust_std_m_s, esc, rates, imu_noise_scale, accel_range_g, cage.
"""

from __future__ import annotations

import importlib.util
import json
import math
import random
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
MISSIONS = HERE.parent
ROOT = MISSIONS.parent
SUITES = MISSIONS / "suites"

N_SCENARIOS = 320
# campaign seed -> (suite name, folder); seed 3, a second hold-out, was drawn in session 16 once seed 2's
# false-positive runs had been read (session 15) to find their mechanisms
# seed 4, a third, was drawn in session 21 once seeds 2 and 3 had both been looked into
CAMPAIGNS = {1: ("random", "s1"), 2: ("random_holdout", "s2"), 3: ("random_holdout3", "s3"),
             4: ("random_holdout4", "s4")}
VEHICLES = ("x8_coaxial", "quad_x", "octo_x", "px4_sih_quadx", "small_quad")  # config/<name>.yaml
OBSTACLE_WEIGHTS = {"wall": 0.40, "pole": 0.15, "corner": 0.15, "twowalls": 0.15, "branch": 0.15}
SPEED = (0.3, 3.0)
INCIDENCE = (0.0, 75.0)
VEHICLE_YAW = (0.0, 90.0)
NEAR_END = (0.5, 3.0)
POLE_RADIUS = (0.05, 0.15)
POLE_OFFSET_FRACTION = 0.95
CORNER_LENGTH = (1.5, 3.0)
TWO_WALL_GAP = (2.5, 4.0)
TWO_WALL_SHIFT = (1.0, 3.0)
BRANCH_LENGTH = (6.0, 10.0)
BRANCH_SHIFT_M = 1.0
BRANCH_DZ_FRACTION = 0.8
WIND = (0.0, 3.0)
GUST = (0.0, 1.0)
GUST_TAU_S = 2.0
ESC = ("full", "10hz", "off")
RATES = ("default", "px4")
PX4_RATES_CONFIG = "../../config/streams/px4_default_rates.yaml"  # relative to the suite file
IMU_SCALE = (1.0, 2.0)
P_CLIP = 1.0 / 3.0
ACCEL_RANGE_M_S2 = 156.9  # +-16 g
P_COMPLIANT = 1.0 / 3.0
CONTACT_S = 0.01  # compliant cage: ~10 ms contact, k = m (pi / CONTACT_S)^2
COMPLIANT_ZETA = 0.1

ACCEL = 2.0  # mission.max_accel_m_s2
ALT = 1.5  # take-off altitude and waypoint height (m)
MISSION_START_S = 14.0
MIN_RUN_M = 3.6
EXTRA_S = 40.0
EXTRA_OBSTACLE_S = 30.0
SLOW_M_S = 1.0  # the time limit's speed for the path after the impact: at most 1 m/s (slides are slower)
BEYOND_M = 3.5
DOGLEG_M = 1.0
LEAD_MARGIN_M = 0.15
WALL = {"height_m": 3.0, "thickness_m": 0.2, "friction": 0.4, "restitution": 0.1}
START_CLEARANCE_M = 0.3
APPROACH_CLEARANCE_M = 0.2
SUCCESS = {"wall": "report", "pole": "report", "corner": "report", "twowalls": "report", "branch": "safe"}


def _fmt(x: float) -> str:
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) > 5e-4 else "0"


def _rot(p: tuple[float, float], a: float) -> tuple[float, float]:
    c, s = math.cos(a), math.sin(a)
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


@lru_cache(maxsize=None)
def vehicle_info(vehicle: str) -> dict[str, float]:
    import yaml

    v = yaml.safe_load((ROOT / "config" / f"{vehicle}.yaml").read_text())
    cage = v["cage"]
    if any(abs(float(c)) > 1e-9 for c in cage.get("center_m", (0.0, 0.0, 0.0))):
        raise SystemExit(f"config/{vehicle}.yaml: an off-centre cage is not supported by this generator")
    sx, sy, sz = (float(s) for s in cage["size_m"])
    if abs(sx - sy) > 1e-9:
        raise SystemExit(f"config/{vehicle}.yaml: a non-square cage is not supported by this generator")
    return {"half": sx / 2.0, "half_h": sz / 2.0, "mass": float(v["mass_kg"])}


def compliant_vehicle_text(vehicle: str) -> str:
    """config/<vehicle>.yaml with a compliant cage (k = m (pi / CONTACT_S)^2, zeta COMPLIANT_ZETA)."""
    text = (ROOT / "config" / f"{vehicle}.yaml").read_text()
    m = vehicle_info(vehicle)["mass"]
    k = m * (math.pi / CONTACT_S) ** 2
    c = 2.0 * COMPLIANT_ZETA * math.sqrt(k * m)
    lines = text.splitlines(keepends=True)
    idx = [i for i, ln in enumerate(lines) if ln.rstrip() == "cage:"]
    if len(idx) != 1 or "contact_stiffness_n_m" in text:
        raise SystemExit(f"config/{vehicle}.yaml: expected one 'cage:' block without a compliance")
    lines.insert(idx[0] + 1, f"  contact_stiffness_n_m: {k:.0f}   # m (pi / {CONTACT_S} s)^2: a ~10 ms contact\n"
                             f"  contact_damping_n_s_m: {c:.1f}   # 2 zeta sqrt(k m), zeta {COMPLIANT_ZETA}\n")
    return (f"# Generated by missions/random/generate.py from config/{vehicle}.yaml with a compliant cage: "
            "do not edit by hand, rerun it.\n" + "".join(lines))


# --------------------------------------------------------------------------- geometry (wall frame)


def _cage_corners(half: float, yaw: float) -> list[tuple[float, float]]:
    return [_rot((x, y), yaw) for x, y in ((half, half), (half, -half), (-half, -half), (-half, half))]


def _seg_dist(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    L2 = dx * dx + dy * dy
    u = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2))
    return math.hypot(p[0] - a[0] - u * dx, p[1] - a[1] - u * dy)


def _segs_dist(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float], d: tuple[float, float]) -> float:
    def ccw(p, q, r):  # noqa: ANN001, ANN202
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    if ccw(a, b, c) * ccw(a, b, d) < 0 and ccw(c, d, a) * ccw(c, d, b) < 0:
        return 0.0
    return min(_seg_dist(a, c, d), _seg_dist(b, c, d), _seg_dist(c, a, b), _seg_dist(d, a, b))


class _Wall:
    """A wall (or the footprint of a horizontal cylinder) in the wall frame: a face segment and a thickness
    behind it (toward +n_in)."""

    def __init__(self, name: str, a: tuple[float, float], b: tuple[float, float], n_in: tuple[float, float],
                 thickness: float):
        self.name, self.a, self.b, self.n_in, self.t = name, a, b, n_in, thickness

    def centre_line(self) -> tuple[tuple[float, float], tuple[float, float]]:
        h = self.t / 2.0
        return ((self.a[0] + h * self.n_in[0], self.a[1] + h * self.n_in[1]),
                (self.b[0] + h * self.n_in[0], self.b[1] + h * self.n_in[1]))

    def dist(self, p: tuple[float, float]) -> float:
        """Point to the wall's footprint (0 inside)."""
        a, b = self.centre_line()
        return max(0.0, _seg_dist(p, a, b) - self.t / 2.0)

    def seg_dist(self, p: tuple[float, float], q: tuple[float, float]) -> float:
        a, b = self.centre_line()
        return max(0.0, _segs_dist(p, q, a, b) - self.t / 2.0)


def _first_touch_wall(half: float, yaw: float, theta: float) -> tuple[float, float, float]:
    """Wall face normal -x (x into the wall), path direction at angle theta to +x: (ext, y_lo, y_hi): the
    leading extent of the cage along +x and the y range (relative to the CoM) of the leading points."""
    cs = _cage_corners(half, yaw)
    ext = max(c[0] for c in cs)
    lead = [c[1] for c in cs if c[0] > ext - 1e-6]
    return ext, min(lead), max(lead)


def _point_polygon_dist(p: tuple[float, float], poly: list[tuple[float, float]]) -> float:
    inside = True
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < 0:
            inside = False
    if inside:
        return 0.0
    return min(_seg_dist(p, poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly)))


def _pole_x(half: float, yaw: float, offset: float, radius: float) -> float:
    """Pole centre x (CoM at the origin, flying +x) at which a pole at lateral ``offset`` first touches the cage."""
    poly = _cage_corners(half, yaw)  # counter-clockwise in (x, y)
    lo, hi = 0.0, 2.0 * half + radius + 0.01
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _point_polygon_dist((mid, offset), poly) < radius:
            lo = mid
        else:
            hi = mid
    return hi


def _u(rng: random.Random, lo: float, hi: float, nd: int) -> float:
    return round(rng.uniform(lo, hi), nd)


def draw(rng: random.Random) -> dict[str, Any]:
    """One scenario's parameters (the order of the draws is part of the distribution: do not reorder)."""
    d: dict[str, Any] = {}
    d["vehicle"] = rng.choice(VEHICLES)
    d["obstacle"] = rng.choices(list(OBSTACLE_WEIGHTS), weights=list(OBSTACLE_WEIGHTS.values()))[0]
    d["speed_m_s"] = _u(rng, *SPEED, 2)
    d["incidence_deg"] = _u(rng, *INCIDENCE, 1)
    d["wall_yaw_deg"] = _u(rng, 0.0, 360.0, 1) % 360.0
    d["vehicle_yaw_deg"] = _u(rng, *VEHICLE_YAW, 1)
    d["side"] = rng.choice(("L", "R"))
    d["near_end_m"] = _u(rng, *NEAR_END, 2)
    d["radius_m"] = round(round(rng.uniform(*POLE_RADIUS) / 0.005) * 0.005, 3)
    d["offset_fraction"] = rng.uniform(-POLE_OFFSET_FRACTION, POLE_OFFSET_FRACTION)
    d["corner_length_m"] = _u(rng, *CORNER_LENGTH, 2)
    d["gap_m"] = _u(rng, *TWO_WALL_GAP, 2)
    d["shift_m"] = _u(rng, *TWO_WALL_SHIFT, 2)
    d["near2_m"] = _u(rng, *NEAR_END, 2)
    d["branch_length_m"] = _u(rng, *BRANCH_LENGTH, 2)
    d["branch_shift_m"] = _u(rng, -BRANCH_SHIFT_M, BRANCH_SHIFT_M, 2)
    d["branch_dz_fraction"] = rng.uniform(-BRANCH_DZ_FRACTION, BRANCH_DZ_FRACTION)
    d["wind_m_s"] = _u(rng, *WIND, 2)
    d["wind_dir_deg"] = _u(rng, 0.0, 360.0, 1) % 360.0
    d["gust_std_m_s"] = _u(rng, *GUST, 2)
    d["esc"] = rng.choice(ESC)
    d["rates"] = rng.choice(RATES)
    d["imu_noise_scale"] = _u(rng, *IMU_SCALE, 2)
    d["accel_range_g"] = 16.0 if rng.random() < P_CLIP else 0.0
    d["cage"] = "compliant" if rng.random() < P_COMPLIANT else "rigid"
    if d["obstacle"] == "pole":
        d["incidence_deg"] = 0.0
    return d


def build(d: dict[str, Any]) -> dict[str, Any]:
    """The scene of a draw in the world frame: obstacles, start yaw, waypoints, time limit, the values used
    (near_end_m, offset_m...), and the geometry checks' inputs. Raises ValueError when the draw is unusable."""
    info = vehicle_info(d["vehicle"])
    half, half_h = info["half"], info["half_h"]
    hd = half * math.sqrt(2.0)
    v, ob = d["speed_m_s"], d["obstacle"]
    th = math.radians(d["incidence_deg"])
    sgn = -1.0 if d["side"] == "L" else 1.0
    phi = sgn * th  # path yaw in the wall frame
    dv = (math.cos(phi), math.sin(phi))
    yaw_rel = math.radians(d["vehicle_yaw_deg"])
    veh_yaw = phi + yaw_rel  # vehicle yaw in the wall frame
    x_run = max(MIN_RUN_M, v * v / (2 * ACCEL) + 2.0 + 0.5 * v)
    t = WALL["thickness_m"]
    walls: list[_Wall] = []  # for the checks (in the wall frame)
    out: dict[str, Any] = {"walls": [], "cylinders": [], "near_end_m": 0.0, "radius_m": 0.0, "offset_m": 0.0}
    n_extra = 0
    around = 0.0  # along the first obstacle from the contact to its nearer end (to get around it)
    x_face = 0.0
    if ob == "pole":
        r = d["radius_m"]
        w_proj = max(abs(c[1]) for c in _cage_corners(half, yaw_rel))  # half-width across the path (path frame)
        off = round(d["offset_fraction"] * w_proj, 3)
        xp = _pole_x(half, yaw_rel, off, r)  # relative to the CoM at first touch, path frame = wall frame (phi 0)
        phi, dv, veh_yaw = 0.0, (1.0, 0.0), yaw_rel
        contact = (0.0, 0.0)
        start = (-x_run, 0.0)
        pole = (xp, off)
        out["cylinders"].append({"name": "pole", "c": pole, "z": -ALT, "radius_m": r, "length_m": WALL["height_m"],
                                 "axis": "vertical", "yaw": None})
        walls.append(_Wall("pole", (xp - r, off), (xp - r, off), (1.0, 0.0), 2 * r))  # footprint ~ a 2r square
        wps = [(xp + BEYOND_M + half, 0.0)]
        out.update(radius_m=r, offset_m=off)
        first = "pole"
    else:
        ext, y_lo, y_hi = _first_touch_wall(half, veh_yaw, th)
        d_before = ext / math.cos(th)  # CoM distance along the path from first touch to the face crossing
        contact = (x_face - d_before * dv[0], -d_before * dv[1])  # CoM at first touch
        start = (contact[0] - x_run * dv[0], contact[1] - x_run * dv[1])
        lead_near = max(sgn * (contact[1] + y_lo), sgn * (contact[1] + y_hi))  # toward the nearer end
        lat = abs(contact[1])
        far = 2.0 + hd + lat
        if ob == "branch":
            r = d["radius_m"]
            thick = 2 * r
            length = d["branch_length_m"]
            ys = d["branch_shift_m"]
            y_a, y_b = ys - length / 2.0, ys + length / 2.0
            around = min(abs(y_a - contact[1]), abs(y_b - contact[1]))
            if not (y_a < min(contact[1] + y_lo, 0.0) - 0.3 and y_b > max(contact[1] + y_hi, 0.0) + 0.3):
                raise ValueError("branch does not span the path")
            dz = d["branch_dz_fraction"] * half_h
            out["cylinders"].append({"name": "branch", "c": (x_face + r, 0.5 * (y_a + y_b)), "z": -ALT + dz,
                                     "radius_m": r, "length_m": length, "axis": "horizontal", "yaw": "wall"})
            walls.append(_Wall("branch", (x_face, y_a), (x_face, y_b), (1.0, 0.0), thick))
            out.update(radius_m=r)
            wps = [(x_face + (BEYOND_M + half) * dv[0], (BEYOND_M + half) * dv[1])]
            first = "branch"
        else:
            near = max(d["near_end_m"], lead_near + LEAD_MARGIN_M)
            if ob == "corner":
                near = max(near, hd + START_CLEARANCE_M)
            near = round(near, 2)
            out["near_end_m"] = near
            around = near + lat
            y_near, y_far = sgn * near, -sgn * far
            walls.append(_Wall("wall", (x_face, y_far), (x_face, y_near), (1.0, 0.0), t))
            first = "wall"
            # waypoint 1 on the path line beyond the wall, the cage clear of its back
            beyond = max(BEYOND_M + half, (t + hd + 0.3) / math.cos(th))
            w1 = (x_face + beyond * dv[0], beyond * dv[1])
            if ob == "wall":
                wps = [w1]
                if sgn * w1[1] < DOGLEG_M:
                    wps.append((w1[0], sgn * DOGLEG_M))
            elif ob == "corner":
                lb = d["corner_length_m"]
                # second wall: its inner face on y = sgn * near, from x_face - lb to the first wall's back
                walls.append(_Wall("wall_b", (x_face - lb, sgn * near), (x_face + t, sgn * near), (0.0, sgn), t))
                n_extra = 1
                goal = (x_face + t + 2.5, sgn * (near + t + 1.0))
                wps = [w1, goal]
            else:  # twowalls
                gap = d["gap_m"] + 2 * hd
                x2 = x_face + t + gap  # second wall's face
                xm = x_face + t + gap / 2.0
                w1 = (xm, (xm - x_face) * math.tan(phi))
                goal = (x2 + t + 2.5, w1[1] + sgn * d["shift_m"])
                # leg w1 -> goal crosses x2 at y_b; the leg from the first wall's end to the goal too
                y_b = w1[1] + (goal[1] - w1[1]) * (x2 - w1[0]) / (goal[0] - w1[0])
                rr = (x_face + t + hd, sgn * (near + hd))
                y_b2 = rr[1] + (goal[1] - rr[1]) * (x2 - rr[0]) / (goal[0] - rr[0])
                y2_near = max(sgn * y_b, sgn * y_b2) * sgn + sgn * d["near2_m"]
                y2_far = min(sgn * y_b, sgn * y_b2, 0.0) * sgn - sgn * (2.0 + hd)
                walls.append(_Wall("wall_2", (x2, y2_far), (x2, y2_near), (1.0, 0.0), t))
                out["near2_m"] = d["near2_m"]
                n_extra = 1
                wps = [w1, goal]
    # time limit: the expected first touch + EXTRA_S + the path after the impact / v (+ per further obstacle)
    d_acc = v * v / (2 * ACCEL)
    t_impact = MISSION_START_S + v / ACCEL + (x_run - d_acc) / v
    path_after = 0.0
    p = contact
    for w in wps:
        path_after += math.hypot(w[0] - p[0], w[1] - p[1])
        p = w
    limit = math.ceil(t_impact + EXTRA_S + (path_after + around) / min(v, SLOW_M_S) + EXTRA_OBSTACLE_S * n_extra)
    # checks in the wall frame
    for w in walls:
        if w.dist(start) < hd + START_CLEARANCE_M:
            raise ValueError(f"start too close to {w.name}")
        if w.name != first and w.seg_dist(start, contact) < hd + APPROACH_CLEARANCE_M:
            raise ValueError(f"approach passes {w.name}")
    # to the world frame: start at the origin, rotated by the wall yaw (the wall-frame y axis = length axis)
    rho = math.radians(d["wall_yaw_deg"] - 90.0)

    def world(q: tuple[float, float]) -> tuple[float, float]:
        return _rot((q[0] - start[0], q[1] - start[1]), rho)

    wall_yaw = d["wall_yaw_deg"]
    out["world_walls"] = []
    for w in walls:
        if w.name in ("pole", "branch"):
            continue
        a, b = w.centre_line()
        c = world((0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])))
        seg_yaw = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]) + rho)
        out["world_walls"].append({"name": w.name, "c": c, "yaw_deg": seg_yaw % 180.0,
                                   "length_m": math.hypot(b[0] - a[0], b[1] - a[1])})
    out["world_cylinders"] = [{**cy, "c": world(cy["c"]), "yaw_deg": wall_yaw % 180.0}
                              for cy in out["cylinders"]]
    out["waypoints"] = [world(w) for w in wps]
    out["yaw_deg"] = _wrap(math.degrees(veh_yaw + rho))
    out["limit_s"] = limit
    out["t_impact"] = t_impact
    return out


def scenario_text(name: str, d: dict[str, Any], g: dict[str, Any], vehicle_rel: str) -> str:
    ob = d["obstacle"]
    what = {"wall": "a straight finite wall", "pole": f"a vertical pole (radius {g['radius_m']:g} m) hit "
            f"{g['offset_m']:g} m off the cage centre", "corner": "a concave corner (two walls at 90 deg, the goal "
            "behind it)", "twowalls": "two walls in sequence", "branch": f"a horizontal branch (radius "
            f"{g['radius_m']:g} m) across the path"}[ob]
    desc = (f"Random campaign: {d['vehicle']} ({d['cage']} cage) at {d['speed_m_s']:g} m/s toward {what}, "
            f"incidence {d['incidence_deg']:g} deg, wall yaw {d['wall_yaw_deg']:g} deg, vehicle yaw "
            f"{d['vehicle_yaw_deg']:g} deg to the path, wind {d['wind_m_s']:g} m/s toward {d['wind_dir_deg']:g} deg "
            f"gusts {d['gust_std_m_s']:g} m/s, ESC {d['esc']}, rates {d['rates']}, IMU noise x{d['imu_noise_scale']:g}"
            + (", +-16 g accelerometer" if d["accel_range_g"] else "")
            + f". Expected first touch near t = {g['t_impact']:.1f} s.")
    lines = ["# Generated by missions/random/generate.py: do not edit by hand, rerun it.",
             f"name: {name}", f"description: {json.dumps(desc)}", f"vehicle: {vehicle_rel}", "world:",
             "  floor: {friction: 0.8}"]
    if g["world_walls"]:
        lines.append("  walls:")
        for w in g["world_walls"]:
            lines.append(f"    - {{name: {w['name']}, position_m: [{_fmt(w['c'][0])}, {_fmt(w['c'][1])}], "
                         f"yaw_deg: {_fmt(w['yaw_deg'])}, length_m: {_fmt(w['length_m'])}, "
                         f"height_m: {_fmt(WALL['height_m'])}, thickness_m: {_fmt(WALL['thickness_m'])}, "
                         f"friction: {WALL['friction']}, restitution: {WALL['restitution']}}}")
    if g["world_cylinders"]:
        lines.append("  cylinders:")
        for c in g["world_cylinders"]:
            z = c["z"] if c["axis"] == "horizontal" else -WALL["height_m"] / 2.0
            yaw = f", yaw_deg: {_fmt(c['yaw_deg'])}" if c["axis"] == "horizontal" else ""
            lines.append(f"    - {{name: {c['name']}, position_m: [{_fmt(c['c'][0])}, {_fmt(c['c'][1])}, {_fmt(z)}], "
                         f"radius_m: {_fmt(c['radius_m'])}, length_m: {_fmt(c['length_m'])}, axis: {c['axis']}{yaw}, "
                         f"friction: {WALL['friction']}, restitution: {WALL['restitution']}}}")
    lines += [f"start: {{position_m: [0.0, 0.0], yaw_deg: {_fmt(g['yaw_deg'])}}}", "mission:",
              f"  takeoff_altitude_m: {ALT}", f"  max_accel_m_s2: {ACCEL}", "  contact_policy: slide"]
    if ob == "branch":
        lines.append("  end: hold  # success is 'safe' (airborne at the end): a run that gets past holds the goal")
    lines.append("  waypoints:")
    for w in g["waypoints"]:
        lines.append(f"    - {{position_m: [{_fmt(w[0])}, {_fmt(w[1])}, {-ALT}], speed_m_s: {d['speed_m_s']:g}, "
                     f"yaw_deg: {_fmt(g['yaw_deg'])}}}")
    wdir = math.radians(d["wind_dir_deg"])
    wn, we = d["wind_m_s"] * math.cos(wdir), d["wind_m_s"] * math.sin(wdir)
    lines += ["sim:", f"  time_limit_s: {g['limit_s']}", "  seed: 1",
              f"  wind: {{mean_ned_m_s: [{_fmt(wn)}, {_fmt(we)}, 0.0], gust_std_m_s: {d['gust_std_m_s']:g}, "
              f"gust_tau_s: {GUST_TAU_S:g}}}",
              f"  esc_telemetry: {json.dumps(d['esc'])}"]
    imu = f"scale: {d['imu_noise_scale']:g}" + (f", accel_range_m_s2: {ACCEL_RANGE_M_S2}" if d["accel_range_g"] else "")
    lines += ["  sensors:", f"    imu: {{{imu}}}"]
    return "\n".join(lines) + "\n"


def params_of(d: dict[str, Any], g: dict[str, Any]) -> dict[str, Any]:
    return {"family": "random", "obstacle": d["obstacle"], "vehicle": d["vehicle"], "speed_m_s": d["speed_m_s"],
            "incidence_deg": d["incidence_deg"], "wall_yaw_deg": d["wall_yaw_deg"],
            "vehicle_yaw_deg": d["vehicle_yaw_deg"], "side": d["side"], "near_end_m": g["near_end_m"],
            "radius_m": g["radius_m"], "offset_m": g["offset_m"], "wind_m_s": d["wind_m_s"],
            "wind_dir_deg": d["wind_dir_deg"], "gust_std_m_s": d["gust_std_m_s"], "esc": d["esc"],
            "rates": d["rates"], "imu_noise_scale": d["imu_noise_scale"], "accel_range_g": d["accel_range_g"],
            "cage": d["cage"]}


def campaign(seed: int, n: int = N_SCENARIOS) -> tuple[dict[str, str], list[dict[str, Any]], int]:
    """Scenario files (file name -> text), suite entries (name, params, success, rates) and the number of
    redrawn (unusable) draws of the campaign ``seed``."""
    folder = CAMPAIGNS[seed][1]
    rng = random.Random(seed)
    files: dict[str, str] = {}
    entries: list[dict[str, Any]] = []
    redrawn = 0
    for i in range(1, n + 1):
        while True:
            d = draw(rng)
            try:
                g = build(d)
                break
            except ValueError:
                redrawn += 1
        name = f"r{i:03d}_{d['obstacle']}_{d['vehicle']}"
        vehicle_rel = (f"../vehicles/{d['vehicle']}_compliant.yaml" if d["cage"] == "compliant"
                       else f"../../../config/{d['vehicle']}.yaml")
        files[f"{name}.yaml"] = scenario_text(name, d, g, vehicle_rel)
        entries.append({"path": f"../random/{folder}/{name}.yaml", "params": params_of(d, g),
                        "success": SUCCESS[d["obstacle"]], "rates": d["rates"]})
    return files, entries, redrawn


def _suite_module() -> Any:
    spec = importlib.util.spec_from_file_location("suites_generate", SUITES / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def suite_text(seed: int, entries: list[dict[str, Any]]) -> str:
    flow = _suite_module()._flow
    name, folder = CAMPAIGNS[seed]
    role = ("used for tuning" if seed == 1 else "the hold-out: kept out of all tuning, it checks that the tuning on "
            "random.yaml did not overfit" if seed == 2 else "a second hold-out, drawn when the first had been looked "
            "into (session 16): kept out of all tuning" if seed == 3 else "a third hold-out, drawn when the first two "
            "had been looked into (session 21): no run of it looked into before its figure")
    desc = (f"Randomized campaign (issue 14), campaign seed {seed}, {role}: {len(entries)} scenarios "
            f"(missions/random/{folder}/) drawn by missions/random/generate.py (its docstring: the distribution), "
            "every vehicle x wall / pole / corner / two walls / branch x speed 0.3-3.0 m/s x incidence 0-75 deg x "
            "any wall yaw x wind 0-3 m/s x ESC and stream rates x IMU noise x1-x2 x rigid or compliant cage x "
            "+-16 g clipping; contact and baseline side by side, scenario seed 1.")
    lines = ["# Generated by missions/random/generate.py: do not edit by hand, rerun it.",
             f"name: {name}", f"description: {json.dumps(desc)}", "seeds: [1]", "controller: both", "scenarios:"]
    for e in entries:
        parts = [f"path: {e['path']}", f"params: {flow(e['params'])}", f"success: {e['success']}"]
        if e["rates"] == "px4":
            parts.append(f"companion_config: {PX4_RATES_CONFIG}")
        lines.append("  - {" + ", ".join(parts) + "}")
    return "\n".join(lines) + "\n"


def main() -> None:
    vdir = HERE / "vehicles"
    vdir.mkdir(exist_ok=True)
    for old in vdir.glob("*.yaml"):
        old.unlink()
    for vehicle in VEHICLES:
        (vdir / f"{vehicle}_compliant.yaml").write_text(compliant_vehicle_text(vehicle))
    for seed, (suite, folder) in CAMPAIGNS.items():
        files, entries, redrawn = campaign(seed)
        d = HERE / folder
        d.mkdir(exist_ok=True)
        for old in d.glob("*.yaml"):
            old.unlink()
        for fname, text in files.items():
            (d / fname).write_text(text)
        (SUITES / f"{suite}.yaml").write_text(suite_text(seed, entries))
        counts: dict[str, int] = {}
        for e in entries:
            counts[e["params"]["obstacle"]] = counts.get(e["params"]["obstacle"], 0) + 1
        print(f"seed {seed}: wrote {len(files)} scenarios to {d} and {SUITES / (suite + '.yaml')} "
              f"({redrawn} draws redrawn); {counts}")
    sys.path.insert(0, str(ROOT))
    from companion.evaluation.sweep import load_suite

    for seed, (suite, _folder) in CAMPAIGNS.items():
        ls = load_suite(SUITES / f"{suite}.yaml")
        print(f"{suite}.yaml: {len(ls.scenarios)} scenarios load, controller {ls.suite.controller}")


if __name__ == "__main__":
    main()
