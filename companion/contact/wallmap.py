"""Online wall line and the approach-phase helpers (DESIGN.md 7, thesis 2.3.1-2.4.1, 2.6).

**Line model** (horizontal NED plane, x north, y east). Angle/offset form, never ``y = m x + q``:
points ``x`` on the wall satisfy ``n·x = d`` with ``n = (cos θ, sin θ)``; ``n`` points *from the
wall into the vehicle side* (the same sense as the contact normal, DESIGN.md 6). The tangent is
``t = (-sin θ, cos θ)`` (``n`` turned +90° about NED down). ``signed_distance(p) = n·p - d`` is
positive on the vehicle side; ``along(p) = t·p`` orders points along the wall.

**Fit** (weighted total least squares): the line through the weighted mean of the points along the
principal direction of their weighted scatter, so walls parallel to any axis work. Running sums
(relative to a fixed origin, so no cancellation) over a bounded ring buffer make a refit O(1);
the sums are rebuilt from the buffer every ``capacity`` evictions so they cannot drift.

**Prior** (from APPROACH): ``init_prior(normal_xy, point_xy, weight)`` adds a pseudo-observation:
the point with weight ``prior_weight * weight`` and a virtual spread ``prior_length_m`` along the
prior tangent with the same weight. With few points the prior fixes the direction; as the traced
span grows the data dominate (the prior's pull on the angle falls like ``w_p ℓ² / Σ w s²``).

**Gating** (every rejection is counted by reason): non-finite or ``weight < min_weight``; once the
line is *established* (``n_establish`` points and a fit), points farther than
``max(gate_m, gate_sigma * rms)`` from the line, points whose ``normal_hint_xy`` disagrees with
``n`` by more than ``normal_gate_rad``, and points that go backwards along the direction of travel
by more than ``backtrack_m`` (motion consistency, thesis 2.4.1). Before that only the prior gate
``gate_prior_m`` applies. The travel direction is ``set_direction(±1)`` or, if not set, inferred
from the traced span once it exceeds ``direction_span_m``. A point closer than ``min_spacing_m``
to the first sample of the last stored one is merged into it (weighted mean, weight capped at ``max_point_weight``), so
a vehicle pressed against one spot does not flush the buffer.

**Refits** are rate-limited: after an accepted point, at most every ``refit_period_s`` (immediately
while fewer than ``n_establish`` points are stored). ``refit(t)`` forces one.

**Confidence** in [0, 1]: ``(1 - exp(-W/w_conf)) / (1 + (σ_θ/θ_ref)²) / (1 + (rms/rms_ref)²)`` with
``W`` the total point weight, ``σ_θ ≈ sqrt(λ_min / (λ_max (N_eff - 2)))`` the angle standard error
of the data-only fit (``N_eff = W²/Σw²``) and ``rms = sqrt(λ_min)``; with a prior it is at least
``prior_confidence`` (the prior comes from an APPROACH that accumulated ``Σw > W_min``, and SLIDE
needs some confidence to move tangentially, which is what spreads the points).

The line itself (:class:`WallLine`) is in :mod:`companion.contact.wall_line`; the APPROACH
confidence weights, the circular yaw mean, the cage-face yaw choice and the yaw-rate law are in
:mod:`companion.contact.approach_helpers`.

Parameters: :class:`companion.config.WallMapConfig` (``wall_map:`` in the companion file).

Pure, deterministic, plain floats on the per-sample path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companion.config import WallMapConfig
from companion.contact.wall_line import WallLine
from companion.maths.rotations import wrap_pi

Vec2 = tuple[float, float]

class WallMap:
    """Online weighted-TLS wall line from gated contact points (see the module docstring)."""

    def __init__(self, cfg: WallMapConfig | None = None):
        self.cfg = cfg if cfg is not None else WallMapConfig()
        cap = self.cfg.capacity
        self._x = [0.0] * cap
        self._y = [0.0] * cap
        self._w = [0.0] * cap
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the points, the prior, the direction and the line (yaw-deviation reset)."""
        self._n = 0
        self._head = 0  # next slot
        self._ox = self._oy = None  # origin of the running sums
        self._ax = self._ay = 0.0  # first sample of the last stored point (merge anchor)
        self._sw = self._sx = self._sy = self._sxx = self._sxy = self._syy = self._sw2 = 0.0
        self._evictions = 0
        self._hint_x = self._hint_y = 0.0
        self._z_w = self._z_sum = 0.0
        self._prior: tuple[float, float, float, float, float, float] | None = None  # nx, ny, px, py, w_point, w_dir
        self._ext_stale = False  # points were stored while there was no line to order them
        self._dir = 0  # travel direction along t: +1 / -1 / 0 unknown
        self._dir_fixed = False
        self._first_xy: Vec2 | None = None
        self._lo: Vec2 | None = None  # extreme points along t
        self._hi: Vec2 | None = None
        self._line: WallLine | None = None
        self._fitted = False
        self._dirty = False
        self._t_fit = -math.inf
        self.accepted = 0
        self.rejected: dict[str, int] = {"invalid": 0, "weight": 0, "distance": 0, "normal": 0, "motion": 0}

    def init_prior(self, normal_xy: Sequence[float], point_xy: Sequence[float] | None = None, weight: float = 1.0,
                   t: float | None = None) -> bool:
        """Initialize from a wall normal (e.g. from the APPROACH yaw mean) and a point on the wall
        (e.g. the contact point). Returns False (nothing changed) for an unusable normal."""
        nx, ny = float(normal_xy[0]), float(normal_xy[1])
        h = math.hypot(nx, ny)
        if not (h > 1e-6 and math.isfinite(h)) or not (weight > 0.0 and math.isfinite(weight)):
            return False
        nx, ny = nx / h, ny / h
        if point_xy is not None and math.isfinite(point_xy[0]) and math.isfinite(point_xy[1]):
            px, py, has_p = float(point_xy[0]), float(point_xy[1]), True
        else:
            px, py, has_p = 0.0, 0.0, False
        w = self.cfg.prior_weight * weight
        self._prior = (nx, ny, px, py, w if has_p else 0.0, w)
        if self._ox is None and has_p:
            self._ox, self._oy = px, py
        if self._lo is None and has_p:
            self._lo = self._hi = (px, py)
        self._refit(-math.inf if t is None else t)
        return True

    def set_direction(self, sign: int) -> None:
        """Travel direction along the line's tangent (+1 / -1); 0 lets the map infer it."""
        self._dir = 1 if sign > 0 else -1 if sign < 0 else 0
        self._dir_fixed = sign != 0

    @property
    def direction(self) -> int:
        return self._dir

    @property
    def n_points(self) -> int:
        return self._n

    def established(self) -> bool:
        return self._fitted and self._n >= self.cfg.n_establish

    def line(self) -> WallLine | None:
        """The last fitted (or prior) line; None before any information."""
        return self._line

    def signed_distance(self, p_xy: Sequence[float]) -> float | None:
        ln = self._line
        return None if ln is None else ln.signed_distance(p_xy)

    def along(self, p_xy: Sequence[float]) -> float | None:
        ln = self._line
        return None if ln is None else ln.along(p_xy)

    # ------------------------------------------------------------------ points
    def add(self, t: float, point_xy: Sequence[float], weight: float, normal_hint_xy: Sequence[float] | None = None) -> bool:
        """Offer a contact point (NED x, y[, z]) with its confidence. Returns True if it was accepted."""
        c = self.cfg
        px, py = point_xy[0], point_xy[1]
        if not (math.isfinite(px + py + weight + t)):
            self.rejected["invalid"] += 1
            return False
        if not weight >= c.min_weight:
            self.rejected["weight"] += 1
            return False
        hx = hy = 0.0
        if normal_hint_xy is not None:
            hx, hy = normal_hint_xy[0], normal_hint_xy[1]
            hn = math.hypot(hx, hy)
            if hn > 1e-6 and math.isfinite(hn):
                hx, hy = hx / hn, hy / hn
            else:
                hx = hy = 0.0
        ln = self._line
        if ln is not None:
            nx, ny = ln.n_xy
            sd = nx * px + ny * py - ln.offset_m
            est = self.established()
            if est:
                if abs(sd) > max(c.gate_m, c.gate_sigma * ln.rms_m):
                    self.rejected["distance"] += 1
                    return False
                if (hx or hy) and hx * nx + hy * ny < math.cos(c.normal_gate_rad):
                    self.rejected["normal"] += 1
                    return False
            elif self._prior is not None and abs(sd) > c.gate_prior_m:
                self.rejected["distance"] += 1
                return False
            if self._dir != 0 and self._n > 0 and (est or self._dir_fixed):
                tx, ty = ln.t_xy
                j = (self._head - 1) % c.capacity
                ds = tx * (px - self._x[j]) + ty * (py - self._y[j])
                if self._dir * ds < -c.backtrack_m:
                    self.rejected["motion"] += 1
                    return False
        self._store(px, py, weight)
        if hx or hy:
            self._hint_x += weight * hx
            self._hint_y += weight * hy
        if len(point_xy) > 2 and math.isfinite(point_xy[2]):
            self._z_w += weight
            self._z_sum += weight * point_xy[2]
        self.accepted += 1
        self._dirty = True
        self._track_extent(px, py)
        if self._n < c.n_establish or t - self._t_fit >= c.refit_period_s:
            self._refit(t)
        return True

    def _store(self, px: float, py: float, w: float) -> None:
        c = self.cfg
        if self._ox is None:
            self._ox, self._oy = px, py
        if self._first_xy is None:
            self._first_xy = (px, py)
        cap = c.capacity
        if self._n > 0:
            j = (self._head - 1) % cap
            lx, ly, lw = self._x[j], self._y[j], self._w[j]
            if math.hypot(px - self._ax, py - self._ay) < c.min_spacing_m:  # near the last point's first sample
                self._acc(lx, ly, lw, -1.0)
                nw = lw + w
                mx, my = (lw * lx + w * px) / nw, (lw * ly + w * py) / nw
                nw = min(nw, c.max_point_weight)
                self._x[j], self._y[j], self._w[j] = mx, my, nw
                self._acc(mx, my, nw, 1.0)
                return
        i = self._head
        if self._n == cap:
            self._acc(self._x[i], self._y[i], self._w[i], -1.0)
            self._evictions += 1
        else:
            self._n += 1
        self._x[i], self._y[i], self._w[i] = px, py, w
        self._ax, self._ay = px, py
        self._acc(px, py, w, 1.0)
        self._head = (i + 1) % cap
        if self._evictions >= cap:
            self._rebuild()

    def _acc(self, x: float, y: float, w: float, sgn: float) -> None:
        dx, dy = x - self._ox, y - self._oy
        w = sgn * w
        self._sw += w
        self._sx += w * dx
        self._sy += w * dy
        self._sxx += w * dx * dx
        self._sxy += w * dx * dy
        self._syy += w * dy * dy
        self._sw2 += sgn * (w * w)

    def _rebuild(self) -> None:
        self._evictions = 0
        self._sw = self._sx = self._sy = self._sxx = self._sxy = self._syy = self._sw2 = 0.0
        cap = self.cfg.capacity
        for k in range(self._n):
            i = (self._head - 1 - k) % cap
            self._acc(self._x[i], self._y[i], self._w[i], 1.0)

    def _track_extent(self, px: float, py: float) -> None:
        if self._lo is None:
            self._lo = self._hi = (px, py)
            return
        ln = self._line
        if ln is None:
            self._ext_stale = True
            return
        tx, ty = ln.t_xy
        s = tx * px + ty * py
        if s < tx * self._lo[0] + ty * self._lo[1]:
            self._lo = (px, py)
        if s > tx * self._hi[0] + ty * self._hi[1]:
            self._hi = (px, py)

    # ------------------------------------------------------------------ fit
    def refit(self, t: float | None = None) -> WallLine | None:
        """Refit now (ignores the rate limit)."""
        self._refit(-math.inf if t is None else t)
        return self._line

    def _refit(self, t: float) -> None:
        """Refit the line from the running sums and the prior (module docstring); keeps the last
        line when there is nothing to fit or the fit is not finite."""
        self._t_fit = t
        self._dirty = False
        data_ok, conf, rms = self._data_quality()
        fit = self._fit_line(data_ok, conf)
        if fit is None:
            return
        nx, ny, cx, cy, source, conf = fit
        hx, hy = self._sign_reference()
        if nx * hx + ny * hy < 0.0:
            nx, ny = -nx, -ny
        d = nx * cx + ny * cy
        theta = math.atan2(ny, nx)
        tx, ty = -ny, nx
        if not math.isfinite(d + theta + conf):
            return
        self._fitted = data_ok
        ext = self._update_extent(tx, ty)
        self._line = WallLine(wrap_pi(theta), d, (nx, ny), (tx, ty), min(1.0, max(0.0, conf)), self._n, ext,
                              rms, source)
        self._infer_direction(tx, ty)

    def _data_quality(self) -> tuple[bool, float, float]:
        """(data_ok, confidence, rms) of the data-only fit: enough span and aspect for a direction."""
        c = self.cfg
        W = self._sw
        if not (W > 0.0 and self._n >= 2):
            return False, 0.0, 0.0
        mx, my = self._sx / W, self._sy / W
        cxx = max(0.0, self._sxx / W - mx * mx)
        cyy = max(0.0, self._syy / W - my * my)
        cxy = self._sxy / W - mx * my
        half, dd = 0.5 * (cxx + cyy), math.hypot(0.5 * (cxx - cyy), cxy)
        lmax, lmin = half + dd, max(0.0, half - dd)
        data_ok = lmax >= c.min_span_m ** 2 and lmax >= c.min_aspect * lmin
        rms = math.sqrt(lmin)
        n_eff = W * W / self._sw2 if self._sw2 > 0.0 else 1.0
        conf = 0.0
        if data_ok:
            sig_th = math.sqrt(lmin / (lmax * max(n_eff - 2.0, 1.0)))
            conf = (1.0 - math.exp(-W / c.w_conf)) / (1.0 + (sig_th / c.theta_ref_rad) ** 2) \
                / (1.0 + (rms / c.rms_ref_m) ** 2)
        return data_ok, conf, rms

    def _origin(self) -> Vec2:
        return (self._ox if self._ox is not None else 0.0, self._oy if self._oy is not None else 0.0)

    def _combined_scatter(self) -> tuple[float, float, float, float, float, float]:
        """(W, Σx, Σy, Σxx, Σxy, Σyy) of the data plus the prior pseudo-observation (about the origin)."""
        Wt, Sx, Sy, Sxx, Sxy, Syy = self._sw, self._sx, self._sy, self._sxx, self._sxy, self._syy
        pr = self._prior
        if pr is not None:
            ox, oy = self._origin()
            pnx, pny, ppx, ppy, wp_pt, wp = pr
            dx, dy = ppx - ox, ppy - oy
            Wt += wp_pt
            Sx += wp_pt * dx
            Sy += wp_pt * dy
            Sxx += wp_pt * dx * dx
            Sxy += wp_pt * dx * dy
            Syy += wp_pt * dy * dy
            ptx, pty = -pny, pnx
            l2 = wp * self.cfg.prior_length_m ** 2
            Sxx += l2 * ptx * ptx
            Sxy += l2 * ptx * pty
            Syy += l2 * pty * pty
        return Wt, Sx, Sy, Sxx, Sxy, Syy

    def _sign_reference(self) -> Vec2:
        """The reference for the sign of n: the hints, then the prior, then the previous line."""
        hx, hy = self._hint_x, self._hint_y
        if math.hypot(hx, hy) < 1e-9:
            if self._prior is not None:
                hx, hy = self._prior[0], self._prior[1]
            elif self._line is not None:
                hx, hy = self._line.n_xy
        return hx, hy

    def _fit_line(self, data_ok: bool, conf: float) -> tuple[float, float, float, float, str, float] | None:
        """(nx, ny, point x, point y, source, confidence) before the sign choice; None: nothing to fit."""
        pr = self._prior
        W = self._sw
        Wt, Sx, Sy, Sxx, Sxy, Syy = self._combined_scatter()
        ox, oy = self._origin()
        if data_ok or (pr is not None and Wt > 0.0):
            mx, my = Sx / Wt, Sy / Wt
            cxx, cyy, cxy = Sxx - Wt * mx * mx, Syy - Wt * my * my, Sxy - Wt * mx * my
            phi = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)  # tangent direction
            conf = max(conf, self.cfg.prior_confidence) if pr is not None else conf
            return -math.sin(phi), math.cos(phi), mx + ox, my + oy, "fit" if data_ok else "prior", conf
        if W > 0.0 and math.hypot(self._hint_x, self._hint_y) > 1e-9:
            # points without a direction: the line through their mean, normal to the hints
            h = math.hypot(self._hint_x, self._hint_y)
            return self._hint_x / h, self._hint_y / h, self._sx / W + ox, self._sy / W + oy, "hint", 0.0
        return None

    def _update_extent(self, tx: float, ty: float) -> tuple[float, float]:
        """The traced span (s_min, s_max) along the tangent; re-orders the extreme points if needed."""
        if self._ext_stale and self._n > 0:
            self._ext_stale = False
            for k in range(self._n):
                x, y = self._x[k], self._y[k]
                s = tx * x + ty * y
                if s < tx * self._lo[0] + ty * self._lo[1]:
                    self._lo = (x, y)
                if s > tx * self._hi[0] + ty * self._hi[1]:
                    self._hi = (x, y)
        if self._lo is None:
            return (0.0, 0.0)
        a, b = tx * self._lo[0] + ty * self._lo[1], tx * self._hi[0] + ty * self._hi[1]
        if a > b:
            self._lo, self._hi, a, b = self._hi, self._lo, b, a
        return (a, b)

    def _infer_direction(self, tx: float, ty: float) -> None:
        """The travel direction from the traced span, unless set by :meth:`set_direction`."""
        if not self._dir_fixed and self._first_xy is not None and self._n >= 2:
            j = (self._head - 1) % self.cfg.capacity
            span = tx * (self._x[j] - self._first_xy[0]) + ty * (self._y[j] - self._first_xy[1])
            if abs(span) >= self.cfg.direction_span_m:
                self._dir = 1 if span > 0.0 else -1

    # ------------------------------------------------------------------ output
    def points(self) -> list[tuple[float, float, float]]:
        """Stored points (x, y, weight), oldest first."""
        cap = self.cfg.capacity
        start = (self._head - self._n) % cap
        return [(self._x[(start + k) % cap], self._y[(start + k) % cap], self._w[(start + k) % cap]) for k in range(self._n)]

    def to_dict(self, z_ned: float | None = None) -> dict:
        """map.json entry: line angle and offset in NED, the traced extent as two end points."""
        ln = self._line
        z = z_ned if z_ned is not None else (self._z_sum / self._z_w if self._z_w > 0.0 else None)
        base = {"points_used": self._n, "points_accepted": self.accepted, "points_rejected": dict(self.rejected),
                "travel_direction": self._dir}
        if ln is None:
            return {"valid": False, **base}
        return {**ln.to_dict(z), **base}
