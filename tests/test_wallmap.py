"""Online wall line (companion.contact.wallmap): TLS fit, gating, confidence, extent, approach helpers."""

from __future__ import annotations

import math
import random
import time

import pytest

from companion.config import WallMapConfig
from companion.contact.approach_helpers import (CircularMean, approach_weight, circular_mean, face_for_wall,
                                                face_yaw_for_wall, w_normal, w_rot, wall_normal_from_yaw, yaw_for_face,
                                                yaw_rate_law)
from companion.contact.wall_line import line_from
from companion.contact.wallmap import WallMap
from companion.maths.rotations import wrap_pi


def wall_points(theta: float, d: float, s0: float, s1: float, n: int, noise: float, seed: int = 0):
    rnd = random.Random(seed)
    nx, ny = math.cos(theta), math.sin(theta)
    tx, ty = -ny, nx
    out = []
    for i in range(n):
        s = s0 + (s1 - s0) * i / (n - 1)
        e = rnd.gauss(0.0, noise)
        out.append((d * nx + s * tx + e * nx, d * ny + s * ty + e * ny))
    return out, (nx, ny)


@pytest.mark.parametrize("deg", [0.0, 30.0, 60.0, 90.0, 135.0, -150.0, 180.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_known_line(deg: float, seed: int) -> None:
    th, d = math.radians(deg), 1.3
    pts, n = wall_points(th, d, -1.0, 1.0, 40, 0.01, seed)
    wm = WallMap()
    for i, p in enumerate(pts):
        assert wm.add(0.05 * i, p, 1.0, n)
    ln = wm.refit()
    assert ln is not None and ln.source == "fit" and ln.n_points == 40
    assert abs(math.degrees(wrap_pi(ln.theta_rad - th))) < 0.5
    assert abs(ln.offset_m - d) < 0.02
    # n points from the wall into the vehicle side (the hints' sense), t is n turned +90 deg
    assert ln.n_xy[0] * n[0] + ln.n_xy[1] * n[1] > 0.99
    assert ln.t_xy == pytest.approx((-ln.n_xy[1], ln.n_xy[0]))
    # signed distance / along
    p_vehicle = (pts[5][0] + 0.4 * n[0], pts[5][1] + 0.4 * n[1])
    assert wm.signed_distance(p_vehicle) == pytest.approx(0.4, abs=0.03)
    assert ln.along(pts[-1]) - ln.along(pts[0]) == pytest.approx(2.0, abs=0.03)


def test_sign_from_hints_not_from_axes() -> None:
    # same points, opposite hints: opposite normals, same geometric line
    pts, n = wall_points(math.radians(20.0), 0.5, 0.0, 1.0, 20, 0.002)
    a, b = WallMap(), WallMap()
    for i, p in enumerate(pts):
        a.add(0.1 * i, p, 1.0, n)
        b.add(0.1 * i, p, 1.0, (-n[0], -n[1]))
    la, lb = a.refit(), b.refit()
    assert la.n_xy == pytest.approx((-lb.n_xy[0], -lb.n_xy[1]), abs=1e-9)
    assert la.offset_m == pytest.approx(-lb.offset_m, abs=1e-9)


def test_outliers_are_gated() -> None:
    th, d = math.radians(30.0), 2.0
    pts, n = wall_points(th, d, -1.0, 1.0, 60, 0.005, 3)
    wm = WallMap()
    rnd = random.Random(7)
    t = 0.0
    for i, p in enumerate(pts):
        t += 0.05
        wm.add(t, p, 1.0, n)
        if i > 12 and i % 4 == 0:  # outliers off the wall (e.g. a bounce), both sides
            off = rnd.choice((-1.0, 1.0)) * rnd.uniform(0.25, 0.6)
            assert not wm.add(t, (p[0] + off * n[0], p[1] + off * n[1]), 1.0, n)
    ln = wm.refit()
    assert wm.rejected["distance"] == sum(1 for i in range(60) if i > 12 and i % 4 == 0)
    assert abs(math.degrees(wrap_pi(ln.theta_rad - th))) < 0.5 and abs(ln.offset_m - d) < 0.01
    # a point whose normal hint disagrees with the line is rejected too
    assert not wm.add(t + 1.0, pts[-1], 1.0, (n[1], -n[0]))
    assert wm.rejected["normal"] == 1
    # without gating the same outliers would have pulled the line
    raw = WallMap(WallMapConfig(gate_m=10.0, gate_sigma=0.0))
    rnd = random.Random(7)
    for i, p in enumerate(pts):
        raw.add(0.05 * i, p, 1.0, n)
        if i > 12 and i % 4 == 0:
            off = rnd.choice((-1.0, 1.0)) * rnd.uniform(0.25, 0.6)
            raw.add(0.05 * i, (p[0] + off * n[0], p[1] + off * n[1]), 1.0, n)
    assert raw.refit().rms_m > 3.0 * ln.rms_m


def test_motion_consistency_gating() -> None:
    pts, n = wall_points(0.0, 1.0, 0.0, 1.0, 30, 0.0)
    wm = WallMap()
    for i, p in enumerate(pts):
        wm.add(0.1 * i, p, 1.0, n)
    ln = wm.refit()
    assert wm.direction == (1 if ln.along(pts[-1]) > ln.along(pts[0]) else -1)
    # a point 0.3 m backwards along the travel direction (on the line) is inconsistent with the motion
    back = (pts[-1][0] - 0.3 * wm.direction * ln.t_xy[0], pts[-1][1] - 0.3 * wm.direction * ln.t_xy[1])
    assert not wm.add(10.0, back, 1.0, n)
    assert wm.rejected["motion"] == 1
    # small backwards jitter is tolerated
    jitter = (pts[-1][0] - 0.02 * wm.direction * ln.t_xy[0], pts[-1][1] - 0.02 * wm.direction * ln.t_xy[1])
    assert wm.add(10.1, jitter, 1.0, n)
    # an explicit direction wins
    wm2 = WallMap()
    wm2.set_direction(-1 if wm.direction > 0 else 1)
    wm2.init_prior(n, pts[0])
    assert wm2.add(0.0, pts[0], 1.0, n)
    assert not wm2.add(0.1, pts[10], 1.0, n)


def test_confidence_increases_with_consistent_points() -> None:
    pts, n = wall_points(math.radians(45.0), 0.8, 0.0, 2.0, 80, 0.01, 5)
    wm = WallMap()
    confs = []
    for i, p in enumerate(pts):
        wm.add(0.05 * i, p, 1.0, n)
        if (i + 1) % 10 == 0:
            confs.append(wm.refit().confidence)
    # grows with the weight and the span; only the sample rms of the noise makes it wobble (< 0.01)
    assert all(b > a - 0.01 for a, b in zip(confs, confs[1:])), confs
    assert confs[0] < 0.3 and confs[3] > 0.8 and confs[-1] > 0.85
    # noisier points: lower confidence
    pts2, _ = wall_points(math.radians(45.0), 0.8, 0.0, 2.0, 80, 0.05, 5)
    wm2 = WallMap(WallMapConfig(gate_m=1.0))
    for i, p in enumerate(pts2):
        wm2.add(0.05 * i, p, 1.0, n)
    assert wm2.refit().confidence < confs[-1] - 0.3


def test_extent_tracks_traced_span_beyond_the_buffer() -> None:
    cfg = WallMapConfig(capacity=32)
    pts, n = wall_points(math.radians(-60.0), -0.5, -0.5, 3.5, 200, 0.003, 2)
    wm = WallMap(cfg)
    for i, p in enumerate(pts):
        wm.add(0.02 * i, p, 1.0, n)
        if i == 99:
            mid = wm.refit().extent
            assert mid[1] - mid[0] == pytest.approx(2.0, abs=0.03)
    ln = wm.refit()
    assert ln.n_points == 32  # bounded point set
    assert ln.extent[1] - ln.extent[0] == pytest.approx(4.0, abs=0.03)  # the whole traced span
    d = wm.to_dict(z_ned=-1.5)
    assert d["valid"] and d["points_used"] == 32 and d["points_accepted"] == 200
    (x0, y0, z0), (x1, y1, z1) = d["end_points_ned"]
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(4.0, abs=0.03) and z0 == -1.5
    ends = sorted([pts[0], pts[-1]])
    got = sorted([(x0, y0), (x1, y1)])
    for e, g in zip(ends, got):
        assert math.dist(e, g) < 0.02
    assert d["theta_deg"] == pytest.approx(-60.0, abs=0.5) and d["offset_m"] == pytest.approx(-0.5, abs=0.01)


def test_merging_close_points_keeps_buffer() -> None:
    wm = WallMap(WallMapConfig(capacity=16))
    for i in range(500):  # pressed against one spot at 250 Hz
        wm.add(0.004 * i, (1.0 + 1e-3 * math.sin(i), 2.0), 1.0, (-1.0, 0.0))
    assert wm.n_points == 1
    ln = wm.refit()  # no spread: the line through the point, normal to the hints
    assert ln is not None and ln.source == "hint" and ln.n_xy == pytest.approx((-1.0, 0.0))
    assert ln.offset_m == pytest.approx(-1.0, abs=2e-3)
    # sliding slowly at 250 Hz (1.2 mm per sample): points every ~min_spacing, not one chasing point
    wm = WallMap()
    for i in range(1000):
        wm.add(0.004 * i, (2.0, 0.0012 * i), 1.0, (-1.0, 0.0))
    ln = wm.refit()
    assert wm.n_points == pytest.approx(1.2 / 0.02, abs=3) and ln.source == "fit"
    assert ln.extent[1] - ln.extent[0] == pytest.approx(1.2, abs=0.01)


def test_prior_initializes_and_data_take_over() -> None:
    wm = WallMap()
    assert not wm.init_prior((0.0, 0.0), (0.0, 0.0))
    th_true, d_true = math.radians(10.0), 1.0
    th_prior = th_true + math.radians(6.0)
    p0 = (d_true * math.cos(th_true), d_true * math.sin(th_true))
    assert wm.init_prior((math.cos(th_prior), math.sin(th_prior)), p0, 1.0)
    ln = wm.line()
    assert ln.source == "prior" and ln.theta_rad == pytest.approx(th_prior) and ln.confidence == pytest.approx(0.5)
    # a point far from the prior line is gated
    assert not wm.add(0.0, (p0[0] + 0.6, p0[1]), 1.0)
    pts, n = wall_points(th_true, d_true, 0.0, 2.0, 60, 0.005, 4)
    for i, p in enumerate(pts):
        wm.add(0.05 * i, p, 1.0, n)
    ln = wm.refit()
    assert ln.source == "fit"
    assert abs(math.degrees(wrap_pi(ln.theta_rad - th_true))) < 0.5  # prior pull is small once the span is long


def test_reset_and_invalid_inputs() -> None:
    wm = WallMap()
    assert not wm.add(0.0, (math.nan, 0.0), 1.0)
    assert not wm.add(0.0, (0.0, 0.0), 0.0)
    assert wm.rejected["invalid"] == 1 and wm.rejected["weight"] == 1
    assert wm.line() is None and wm.to_dict()["valid"] is False
    pts, n = wall_points(0.3, 1.0, 0.0, 1.0, 20, 0.0)
    for i, p in enumerate(pts):
        wm.add(0.1 * i, p, 1.0, n)
    assert wm.refit() is not None
    wm.reset()
    assert wm.line() is None and wm.n_points == 0 and wm.accepted == 0
    with pytest.raises(ValueError):
        WallMapConfig(capacity=2)
    with pytest.raises(ValueError):
        WallMapConfig(gate_m=-1.0)


def test_refits_are_rate_limited() -> None:
    wm = WallMap(WallMapConfig(refit_period_s=0.5, n_establish=5))
    pts, n = wall_points(0.0, 1.0, 0.0, 1.0, 50, 0.0)
    for i, p in enumerate(pts[:5]):
        wm.add(0.01 * i, p, 1.0, n)
    first = wm.line()
    wm.add(0.06, pts[5], 1.0, n)
    assert wm.line() is first  # within the refit period: unchanged
    wm.add(0.6, pts[6], 1.0, n)
    assert wm.line() is not first and wm.line().n_points == 7


def test_add_cost() -> None:
    wm = WallMap()
    rnd = random.Random(0)
    ts = []
    for i in range(3000):
        p = (2.0 + rnd.gauss(0.0, 0.01), 0.004 * i)
        a = time.perf_counter()
        wm.add(0.004 * i, p, 0.8, (-1.0, 0.0))
        ts.append(time.perf_counter() - a)
    ts.sort()
    # a sanity bound against an accidental blow-up, not a benchmark (make bench has the figures): 30 us was close
    # to the median on this 2-core VM's slow days
    assert ts[len(ts) // 2] < 100e-6


# --------------------------------------------------------------------------- approach helpers
def test_confidence_weights() -> None:
    assert w_rot(0.0, 2.0) == 1.0 and w_rot(-1.0, 2.0) == pytest.approx(1.0 / 3.0)
    assert w_normal(0.05, 40.0, 0.05) == pytest.approx(0.5)
    assert w_normal(0.0, 40.0, 0.05) > 0.85 and w_normal(-0.3, 40.0, 0.05) < 1e-4
    assert 0.0 <= w_normal(1e6, 40.0, 0.05) < 1e-20  # no overflow
    assert approach_weight(0.5, -0.02, 2.0, 40.0, 0.05) == pytest.approx(w_rot(0.5, 2.0) * w_normal(0.02, 40.0, 0.05))
    assert approach_weight(math.nan, 0.0, 2.0, 40.0, 0.05) == 0.0


def test_circular_mean_across_wrap() -> None:
    deg = [179.0, -179.0, 178.0, -177.0]
    m = circular_mean([math.radians(a) for a in deg])
    assert abs(math.degrees(wrap_pi(m - math.pi))) < 1.0  # near 180, not near 0
    # weighted: the heavy sample dominates
    m = circular_mean([math.radians(170.0), math.radians(-170.0)], [3.0, 1.0])
    assert math.degrees(wrap_pi(m)) == pytest.approx(175.0, abs=0.3)
    cm = CircularMean()
    assert cm.mean() is None
    cm.add(0.1, 0.0)
    cm.add(math.nan, 1.0)
    assert cm.mean() is None and cm.total_weight == 0.0
    cm.add(0.2, 2.0)
    assert cm.mean() == pytest.approx(0.2) and cm.resultant() == pytest.approx(1.0)


def test_face_yaw_for_wall_picks_nearest_of_four() -> None:
    n = (-1.0, 0.0)  # wall to the north of the vehicle
    assert face_yaw_for_wall(n, 0.1) == pytest.approx(0.0)  # +x face north
    assert face_for_wall(n, 0.1)[1] == "+x"
    assert face_yaw_for_wall(n, math.radians(80.0)) == pytest.approx(math.radians(90.0))
    assert face_for_wall(n, math.radians(80.0))[1] == "-y"  # yaw 90: the left (-y) face points north
    assert abs(wrap_pi(face_yaw_for_wall(n, math.radians(-170.0)) - math.pi)) < 1e-9
    assert face_yaw_for_wall(n, math.radians(-100.0)) == pytest.approx(math.radians(-90.0))
    # oblique wall: every answer squares a face; the pick is within 45 deg of the heading
    th = math.radians(30.0)
    n = (math.cos(th), math.sin(th))
    for yaw_deg in range(-180, 180, 7):
        yaw = math.radians(yaw_deg)
        y, face = face_for_wall(n, yaw)
        assert abs(wrap_pi(y - yaw)) <= math.radians(45.0) + 1e-9
        assert wall_normal_from_yaw(y, face) == pytest.approx(n, abs=1e-9)
        assert yaw_for_face(n, face) == pytest.approx(y, abs=1e-9)
        r = round(math.degrees(wrap_pi(y - (th + math.pi))) / 90.0)
        assert abs(math.degrees(wrap_pi(y - (th + math.pi))) - 90.0 * r) < 1e-6


def test_yaw_rate_law_saturates_with_sign() -> None:
    r_max, k = math.radians(30.0), 3.0
    assert yaw_rate_law(0.0, r_max, k) == 0.0
    assert yaw_rate_law(0.1, r_max, k) > 0.0 and yaw_rate_law(-0.1, r_max, k) < 0.0
    assert yaw_rate_law(0.1, r_max, k) == pytest.approx(-yaw_rate_law(-0.1, r_max, k))
    assert yaw_rate_law(0.01, r_max, k) == pytest.approx(r_max * k * 0.01, rel=0.02)  # linear near 0
    assert yaw_rate_law(3.0, r_max, k) == pytest.approx(r_max, rel=1e-3)
    assert abs(yaw_rate_law(-1e9, r_max, k)) <= r_max
    vals = [yaw_rate_law(e, r_max, k) for e in (0.1, 0.3, 1.0, 2.0, 3.1)]
    assert vals == sorted(vals) and max(vals) <= r_max
    assert yaw_rate_law(math.nan, r_max, k) == 0.0


def test_line_from() -> None:
    ln = line_from(math.radians(90.0), 2.0)
    assert ln.n_xy == pytest.approx((0.0, 1.0)) and ln.signed_distance((5.0, 2.5)) == pytest.approx(0.5)
    assert ln.point_at(1.0) == pytest.approx((-1.0, 2.0))
