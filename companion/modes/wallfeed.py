"""Wall-map point acquisition while sliding, and the ``wall_map`` log. Pure.

Points (SLIDE, while touching: estimated external force along the wall normal above APPROACH's
APPROACH's touch force): the centre of the cage face in contact, i.e. the vehicle position moved by the
cage's half size against the wall normal ``n_face`` computed from the *measured* yaw and the chosen
face (``p - h n_face``, not from the line estimate, so the fit is not circular). It needs no
contact-point estimate from the wrench (whose moment arm is noisy for a flat face contact) and with
the face square to the wall it lies on the wall face. Weight ``w = w_r w_n`` (APPROACH's confidence
law), normal hint ``n_face``; only while the face is within ``pipeline.map_face_align_rad`` of the line.
"""

from __future__ import annotations

import math

from companion.config import ApproachConfig, PipelineConfig
from companion.contact.wallmap import WallMap
from companion.contact.approach_helpers import w_normal, w_rot, wall_normal_from_yaw
from companion.contact.wall_line import WallLine
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import q_rotate, yaw_of
from companion.modes import events
from companion.modes.approach import touch_force_n
from companion.modes.interface import PipelineOut
from companion.modes.shaper import Quat, Vec2, Vec3


class WallMapFeeder:
    """Feeds :class:`companion.contact.wallmap.WallMap` with face-centre points and logs it."""

    def __init__(self, wallmap: WallMap, face_half_m: float, approach_cfg: ApproachConfig, pcfg: PipelineConfig,
                 f_touch_n: float):
        self.wallmap = wallmap
        self.face_half_m = face_half_m
        self.acfg = approach_cfg
        self.f_touch_n = f_touch_n  # APPROACH's touch force (N): the face presses on the line
        self.pcfg = pcfg
        self.maps_logged = 0

    def start(self, now: float, p_ned: Vec3, n_xy: Vec2, direction: int) -> tuple[WallLine | None, Vec2]:
        """A fresh map from APPROACH's wall normal: the prior line through the face centre."""
        self.wallmap.reset()
        h = self.face_half_m
        point = (p_ned[0] - h * n_xy[0], p_ned[1] - h * n_xy[1])
        self.wallmap.init_prior(n_xy, point, 1.0, now)
        self.wallmap.set_direction(direction)
        return self.wallmap.line(), point

    def face_point(self, p_ned: Vec3, q_ned_frd: Quat, face: str) -> tuple[Vec3, Vec2]:
        n = wall_normal_from_yaw(yaw_of(q_ned_frd), face)
        h = self.face_half_m
        return (p_ned[0] - h * n[0], p_ned[1] - h * n[1], p_ned[2]), n

    def feed(self, now: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
             est: WrenchEstimate | None, face: str, f_noise_n: float = 0.0) -> None:
        """One SLIDE sample: add the face centre when touching (the estimated force along the line's normal
        above APPROACH's touch force, at least ``approach.touch_noise_sigma`` x ``f_noise_n``) with the face
        flush to the line."""
        line = self.wallmap.line()
        if line is None or est is None or not est.valid:
            return
        f = est.f_ext_frd
        fn = q_rotate(q_ned_frd, f)
        f_n = line.n_xy[0] * fn[0] + line.n_xy[1] * fn[1]
        if not f_n > touch_force_n(self.f_touch_n, self.acfg.touch_noise_sigma, f_noise_n):
            return
        c = self.acfg
        v_n = line.n_xy[0] * v_ned[0] + line.n_xy[1] * v_ned[1]
        w = w_rot(omega_frd[2], c.k_r_s_rad) * w_normal(v_n, c.k_n_s_m, c.v0_m_s)
        point, n_face = self.face_point(p_ned, q_ned_frd, face)
        if abs(math.atan2(n_face[0] * line.n_xy[1] - n_face[1] * line.n_xy[0],
                          n_face[0] * line.n_xy[0] + n_face[1] * line.n_xy[1])) > self.pcfg.map_face_align_rad \
                and (line.extent[1] - line.extent[0] >= 2.0 * self.face_half_m
                     or abs(omega_frd[2]) > c.yaw_rate_align_rad_s):
            # face not flush (e.g. turned by a contact at the wall end): its centre is off the wall. While the
            # points span less than a face (the line is still mostly APPROACH's prior) a face held steady off the
            # line is flush with the wall, the line being wrong: its points are what corrects it (seed 1's r147: a
            # prior 8.4 deg off, the face flush with the wall 8.4 deg from it, no point taken in 9 s of SLIDE, then
            # a false wall end)
            return
        self.wallmap.add(now, point, w, n_face)

    def log(self, now: float, out: PipelineOut, why: str) -> None:
        """A ``wall_map`` event (wall passed, map reset, SLIDE escalated)."""
        self.maps_logged += 1
        events.wall_map(out, now, self.maps_logged, why, self.wallmap.to_dict())
