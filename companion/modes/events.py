"""The contact pipeline's events (``events.jsonl``) and STATUSTEXTs, formatted in one place.

Each function appends to a :class:`companion.modes.interface.PipelineOut`; the texts and data are
the logged interface (``companion.evaluation`` and the tests read them), so they change only on purpose.
"""

from __future__ import annotations

import math

from companion.types import StatusText, MAV_SEVERITY_WARNING
from companion.types import Event
from companion.modes.interface import ContactMode, PipelineOut


def mode_change(out: PipelineOut, now: float, prev: ContactMode, mode: ContactMode, why: str,
                data: dict | None = None) -> None:
    out.events.append(Event(now, "mode", f"{prev} -> {mode}: {why}",
                            {"mode": mode.value, "prev": prev.value, **(data or {})}))


def escalation(out: PipelineOut, now: float, mode: ContactMode, why: str) -> None:
    """A mode gave up: the event and a STATUSTEXT (the safe hover follows)."""
    out.events.append(Event(now, "escalation", f"{mode}: {why}: safe hover", {"mode": mode.value}))
    out.statustexts.append(StatusText(MAV_SEVERITY_WARNING, f"contact: {why[:30]}, hold"))


def start_failed(out: PipelineOut, now: float, text: str) -> None:
    """RETREAT could not start after STABILIZE (no statustext: the hold follows as after a policy hold)."""
    out.events.append(Event(now, "escalation", text, {"mode": ContactMode.STABILIZE.value}))


def abort(out: PipelineOut, now: float) -> None:
    out.events.append(Event(now, "abort", "contact policy abort: handing back to the FC",
                            {"mode": ContactMode.STABILIZE.value}))


def hold_timeout(out: PipelineOut, now: float, timeout_s: float) -> None:
    out.events.append(Event(now, "escalation", f"HOLD: safe hover for {timeout_s:.0f} s "
                            "(mission not resumed): handing back to the FC", {"mode": ContactMode.HOLD.value}))


def wall_map(out: PipelineOut, now: float, number: int, why: str, d: dict) -> None:
    d["reason"] = why
    out.events.append(Event(now, "wall_map", f"wall map #{number} ({why})", d))


def slide_diag(out: PipelineOut, now: float, diag, line, n_points: int) -> None:
    """SLIDE's diagnostics (every 0.5 s while sliding) with the wall line's fit."""
    out.events.append(Event(now, "slide_diag", "slide", {
        "e_psi_deg": math.degrees(diag.e_psi), "dist_m": diag.dist_m, "d_ref_m": diag.d_ref_m,
        "f_n": diag.f_n, "f_t": diag.f_t, "v_t_target": diag.v_t_target, "v_t_cmd": diag.v_t_cmd,
        "alpha_psi": diag.alpha_psi, "alpha_n": diag.alpha_n, "status": diag.status,
        "confidence": line.confidence if line else None, "theta_deg": math.degrees(line.theta_rad) if line else None,
        "offset_m": line.offset_m if line else None, "n_points": n_points}))


def rejoin(out: PipelineOut, now: float, point, segment: int) -> None:
    out.events.append(Event(now, "resume", "clear of the wall: rejoining the path",
                            {"rejoin_ned": list(point), "segment": segment}))


def approach_reversal(out: PipelineOut, now: float, direction: int, count: int) -> None:
    """APPROACH, touching, made no progress along the wall for ``approach.stall_s``: it slides the other way."""
    out.events.append(Event(now, "approach_reversal", f"approach stalled touching: sliding direction {direction:+d}",
                            {"direction": direction, "reversals": count}))


def contact(out: PipelineOut, now: float, number: int, est, det, geo, normal, mode: ContactMode) -> None:
    """A confirmed contact onset: the event and ``contact <channel> <|F|>N face <face>``."""
    f = est.f_ext_frd
    fmag = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    data = {"channel": det.channel, "f_ext_frd": list(est.f_ext_frd), "m_ext_frd": list(est.m_ext_frd),
            "stat_force": det.stat_force, "stat_moment": det.stat_moment, "mode": mode.value,
            "point_ned": list(geo.point_ned) if geo and geo.ok else None,
            "normal_ned": normal,
            "face": geo.face if geo else "", "method": geo.method if geo else "",
            "normal_method": geo.normal_method if geo else "", "source": est.source,
            "moment_source": est.moment_source}
    out.events.append(Event(now, "contact", f"contact #{number} ({det.channel}), |F| {fmag:.1f} N", data))
    face = f" face {geo.face}" if geo and geo.face else ""
    out.statustexts.append(StatusText(MAV_SEVERITY_WARNING, f"contact {det.channel} {fmag:.0f}N{face}"[:50]))


def _list_or_none(v) -> list | None:
    return None if v is None else list(v)


def impact_normal(out: PipelineOut, now: float, res, usable: bool, clipped: bool, mode: ContactMode) -> None:
    """The impact window's refined normal (:mod:`companion.contact.impact`)."""
    n = res.normal_xy
    out.events.append(Event(now, "contact_normal", f"impact normal: {res.method} ({res.why}), "
                            f"{res.rotation_deg:+.1f} deg from the force", {
                                "normal_ned": [n[0], n[1], 0.0] if usable else None, "method": res.method,
                                "why": res.why, "rotation_deg": res.rotation_deg,
                                "v_contact_pre_ned": list(res.v_contact_pre_xy),
                                "v_contact_post_ned": list(res.v_contact_post_xy),
                                "impulse_ned_n_s": list(res.impulse_xy_n_s),
                                "angular_impulse_z_nms": res.angular_impulse_z_nms,
                                "contact_point_frd": _list_or_none(res.contact_point_frd),
                                "raw_impulse_ned_n_s": _list_or_none(res.raw_impulse_ned_n_s),
                                "omega_post_frd": _list_or_none(res.omega_post_frd),
                                "accel_clipped": clipped, "mode": mode.value}))


def clipping(out: PipelineOut, now: float, count: int, prev: int, mode: ContactMode) -> None:
    out.events.append(Event(now, "accel_clipping", f"accelerometer clipping +{count - prev}", {
        "count": count, "delta": count - prev, "mode": mode.value}))
    out.statustexts.append(StatusText(MAV_SEVERITY_WARNING, f"accel clipping +{count - prev}"[:50]))


def contact_end(out: PipelineOut, now: float, mode: ContactMode) -> None:
    out.events.append(Event(now, "contact_end", "contact ended", {"mode": mode.value}))


def flight_noise(out: PipelineOut, now: float, sigma_hv: tuple[float, float], floor_frd, rates: dict,
                 mode: ContactMode, sigma_contact_h: float) -> None:
    """The force floors from the noise learned in free flight moved: the std (the largest of the hold), the
    floors, the implied rate, and the horizontal std the contact modes' force thresholds keep above."""
    out.events.append(Event(now, "flight_noise", f"free-flight force noise {sigma_hv[0]:.2f} N horizontal, "
                            f"{sigma_hv[1]:.2f} N vertical: floors {max(floor_frd[0], floor_frd[1]):.2f} N "
                            f"horizontal, {floor_frd[2]:.2f} N vertical", {
                                "sigma_horizontal_n": sigma_hv[0], "sigma_vertical_n": sigma_hv[1],
                                "sigma_contact_horizontal_n": sigma_contact_h,
                                "force_floor_frd_n": list(floor_frd),
                                "implied_false_alarms_per_h": rates.get("force"),
                                "measured_false_alarms_per_h": rates.get("force_measured"), "mode": mode.value}))
