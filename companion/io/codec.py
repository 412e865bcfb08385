"""The one place where MAVLink meets the companion: encoding, decoding, units, modes.

Everything that knows about MAVLink field names, field order, units, the quaternion order on the
wire, thrust normalization clipping or PX4's ``custom_mode`` layout lives in this package part:
this module (the :class:`Codec`: trust, parsing, encoding), :mod:`companion.io.decoding` (message
ids, unit conversions, :func:`decode`), :mod:`companion.io.framing` (the fast path) and
:mod:`companion.io.signing` (MAVLink 2 signing); every name of those is re-exported here. The rest
of the companion sees the typed, SI, frame-named values of :mod:`companion.types` (``acc_frd``,
``q_ned_frd`` scalar first, ``p_ned``, FC times ``t_fc_s`` in seconds, rotor speeds in rad/s ...).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from companion.io.decoding import (  # noqa: F401  (re-exported: the codec's users import from here)
    _src,
    decode,
    esc_msg,
    esc_status_message,
    imu_msg,
    mavlink,
    MAVLink_esc_status_message,
    ATT_IGNORE_PITCH_RATE,
    ATT_IGNORE_ROLL_RATE,
    ATT_IGNORE_YAW_RATE,
    MSEC_TO_S,
    MSG_ID_ATTITUDE_QUATERNION,
    MSG_ID_COMMAND_ACK,
    MSG_ID_ESC_STATUS,
    MSG_ID_ESTIMATOR_STATUS,
    MSG_ID_EXTENDED_SYS_STATE,
    MSG_ID_HEARTBEAT,
    MSG_ID_HIGHRES_IMU,
    MSG_ID_HOME_POSITION,
    MSG_ID_LOCAL_POSITION_NED,
    MSG_ID_STATUSTEXT,
    MSG_ID_TIMESYNC,
    MSG_ID_VIBRATION,
    NAMED_VALUE_MAX_CHARS,
    NON_VEHICLE_MAV_TYPES,
    RPM_TO_RAD_S,
    STATUSTEXT_MAX_CHARS,
    USEC_TO_S,
)
from companion.io.framing import (  # noqa: F401  (re-exported)
    _fast_decode,
    _wire_to_fields,
    fast_pack,
    fast_unpack,
    frame_msg_id,
    pack,
    split_packets,
)
from companion.io.signing import (  # noqa: F401  (re-exported: the codec's users import them from here)
    MAVLINK_IFLAG_SIGNED,
    SIGNATURE_LEN,
    SIGNING_KEY_LEN,
    SIGNING_EPOCH_UNIX_S,
    SIGNING_MAX_AGE_10US,
    SIG_UNSIGNED,
    SIG_MALFORMED,
    SIG_BAD,
    SIG_REPLAY,
    SIG_STALE,
    SigningKeyError,
    load_signing_key,
    signing_time_now,
    MavlinkSigning,
)
from companion.types import (  # noqa: F401
    CommandLong,
    ImuMsg,
    StatusText,
    Telemetry,
    TimesyncMsg,
    cmd_arm,
    cmd_set_message_interval,
    cmd_set_mode,
    cmd_takeoff,
)


MAX_SOURCE_NOTICES = 16  # foreign sources logged one by one; the rest only counted
MAX_SOURCE_STATS = 32  # foreign sources listed in link_stats (the busiest)


def _finite_all(vals: Sequence[float]) -> bool:
    for v in vals:
        if not math.isfinite(v):
            return False
    return True


class Codec:
    """One pymavlink MAVLink object per link: parses incoming bytes, packs outgoing messages.

    ``srcSystem``/``srcComponent`` come from CompanionConfig (component 191 by default);
    commands and setpoints are addressed to ``target_system``/``target_component``.

    Trust (:meth:`parse`): FC telemetry is taken only from the FC's (system, component): the
    configured ``target_system``/``target_component``, or, with ``target_system`` None, the sender of
    the first autopilot HEARTBEAT (autopilot not MAV_AUTOPILOT_INVALID, a vehicle MAV_TYPE, component
    ``target_component`` unless that is 0), fixed from then on. Everything else is dropped and
    counted: ``foreign_sources`` {(sysid, compid): frames}, ``dropped_before_fc`` (frames before the
    FC was identified). With a ``signing_key`` every outgoing frame is signed and every incoming
    frame must pass :meth:`MavlinkSigning.check` first (``signing.rejected`` {reason: frames}).
    ``notices`` collects (kind, text, data) the first time each source or reason is dropped, for the
    shell to log; :meth:`link_stats` is everything as one dict.
    """

    def __init__(self, system_id: int | None = 1, component_id: int = 191, target_system: int | None = 1,
                 target_component: int = 1, signing_key: bytes | None = None, link_id: int = 0):
        # None: not known yet; :meth:`adopt_system` sets both from the autopilot's HEARTBEAT
        self.system_fixed = system_id is not None
        self.target_fixed = target_system is not None
        self.mav = mavlink.MAVLink(None, srcSystem=system_id or 1, srcComponent=component_id)
        self.mav.robust_parsing = True
        # incoming bytes go through their own parser: ``mav`` may carry a signing key for sending,
        # and pymavlink would then apply its own (weaker) signature rules to what it parses
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self.target_system = target_system or 1
        self.target_component = target_component
        self.fc: tuple[int, int] | None = (int(target_system), int(target_component)) if target_system is not None \
            else None
        self.foreign_sources: dict[tuple[int, int], int] = {}
        self.dropped_before_fc = 0
        self.notices: list[tuple[str, str, dict[str, Any]]] = []
        self._sig_noticed: set[str] = set()
        self.signing = MavlinkSigning(signing_key, link_id) if signing_key is not None else None
        if self.signing is not None:  # pymavlink signs what it packs; :meth:`_pack` sets the timestamp
            self.mav.signing.secret_key = self.signing.key
            self.mav.signing.link_id = self.signing.link_id
            self.mav.signing.sign_outgoing = True

    def adopt_system(self, autopilot_system: int) -> None:
        """Address the autopilot that spoke (and share its system id, as an onboard component does),
        unless the settings fixed them."""
        if not self.target_fixed:
            self.target_system = int(autopilot_system)
        if not self.system_fixed:
            self.mav.srcSystem = int(autopilot_system)

    @classmethod
    def from_config(cls, cfg: Any, signing_key: bytes | None = None) -> "Codec":
        return cls(cfg.system_id, cfg.component_id, cfg.target_system, cfg.target_component, signing_key)

    # ---- receive

    def parse_messages(self, data: bytes) -> list[Any]:
        """Raw pymavlink messages in ``data`` (bad data dropped; no source or signature check)."""
        try:
            msgs = self._rx.parse_buffer(data)
        except mavlink.MAVError:
            return []
        if not msgs:
            return []
        return [m for m in msgs if m.get_type() != "BAD_DATA"]

    def parse(self, data: bytes) -> list[Telemetry]:
        """Typed telemetry from the FC in ``data``, in wire order; ignored, bad, foreign and (when
        signing) unsigned or badly signed messages dropped (counted).

        The per-IMU-sample messages (HIGHRES_IMU, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
        ESC_STATUS) from the FC take a fast path: MAVLink 2 frames are CRC-checked and unpacked
        with struct directly (about 5x cheaper than pymavlink's generic parser); everything
        else and all frames when fastcrc is missing go through pymavlink.
        """
        out: list[Telemetry] = []
        signing = self.signing
        fc = self.fc
        fc_sys, fc_comp = fc if fc is not None else (-1, -1)
        for frame in split_packets(data):
            if signing is not None and signing.check(frame) is not None:
                self._signature_dropped()
                continue
            if len(frame) >= 12 and frame[0] == 0xFD:
                if frame[5] == fc_sys and frame[6] == fc_comp:  # the FC: the hot path
                    t = _fast_decode(frame, signing is not None)
                    if t is not None:
                        out.append(t)
                        continue
                elif fc is not None and not (frame[5] == fc_sys and fc_comp == 0):
                    self._foreign((frame[5], frame[6]))
                    continue
            elif len(frame) >= 8 and frame[0] == 0xFE:
                if fc is not None and not (frame[3] == fc_sys and (fc_comp == 0 or frame[4] == fc_comp)):
                    self._foreign((frame[3], frame[4]))
                    continue
            # else: bytes that start no frame: pymavlink's parser decides (source checked below)
            for m in self.parse_messages(frame):
                if self._from_fc(m):
                    t = decode(m)
                    if t is not None:
                        out.append(t)
        return out

    def _from_fc(self, m: Any) -> bool:
        """Is pymavlink message ``m`` from the FC? Identifies the FC on its first HEARTBEAT."""
        s, c = int(m.get_srcSystem()), int(m.get_srcComponent())
        fc = self.fc
        if fc is None:
            if (m.get_msgId() == MSG_ID_HEARTBEAT and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID
                    and m.type not in NON_VEHICLE_MAV_TYPES
                    and (self.target_component == 0 or c == self.target_component)):
                self.fc = fc = (s, c)
                self.notices.append(("fc_identified", f"FC identified: system {s} component {c} (first autopilot "
                                                      f"HEARTBEAT); telemetry from anyone else is ignored",
                                     {"system": s, "component": c}))
                return True
            self.dropped_before_fc += 1
            return False
        if s == fc[0] and (fc[1] == 0 or c == fc[1]):
            return True
        self._foreign((s, c))
        return False

    def _foreign(self, src: tuple[int, int]) -> None:
        n = self.foreign_sources.get(src, 0)
        self.foreign_sources[src] = n + 1
        if n == 0:
            k = len(self.foreign_sources)
            if k <= MAX_SOURCE_NOTICES:  # a flood of sources is counted, not logged line by line
                fc = f"{self.fc[0]}:{self.fc[1]}" if self.fc is not None else "unknown"
                self.notices.append(("foreign_source", f"ignoring MAVLink from system {src[0]} component {src[1]} "
                                                       f"(not the FC, {fc})", {"system": src[0], "component": src[1]}))
            elif k == MAX_SOURCE_NOTICES + 1:
                self.notices.append(("foreign_source", f"more than {MAX_SOURCE_NOTICES} foreign sources: the rest "
                                                       "are counted (link_stats), not logged", {"sources": k}))

    def _signature_dropped(self) -> None:
        for reason, n in self.signing.rejected.items():
            if n == 1 and reason not in self._sig_noticed:
                self._sig_noticed.add(reason)
                self.notices.append(("signature_rejected", f"dropping MAVLink frames: {reason} (signing is on)",
                                     {"reason": reason}))

    def link_stats(self) -> dict[str, Any]:
        """Counters of what the link dropped and why (JSON-able)."""
        d: dict[str, Any] = {
            "fc": list(self.fc) if self.fc is not None else None,
            # the busiest sources (all of them are in foreign_frames / foreign_source_count)
            "foreign_sources": {f"{s}:{c}": n for (s, c), n in sorted(
                sorted(self.foreign_sources.items(), key=lambda kv: -kv[1])[:MAX_SOURCE_STATS])},
            "foreign_source_count": len(self.foreign_sources),
            "foreign_frames": sum(self.foreign_sources.values()),
            "dropped_before_fc": self.dropped_before_fc,
            "signing": self.signing is not None,
        }
        if self.signing is not None:
            d["signed_accepted"] = self.signing.accepted
            d["signature_rejected"] = dict(sorted(self.signing.rejected.items()))
        return d

    def _pack(self, msg: Any) -> bytes:
        """:func:`pack` on this link, signed when signing is on (timestamp from :class:`MavlinkSigning`)."""
        if self.signing is not None:
            self.mav.signing.timestamp = self.signing.next_timestamp()
        return pack(self.mav, msg)

    # ---- send

    def encode_attitude_target(
        self,
        time_boot_ms: int,
        q_ned_frd: Sequence[float],
        thrust_norm: float,
        body_rates_frd: Sequence[float] | None = None,
    ) -> bytes:
        """SET_ATTITUDE_TARGET. type_mask 7 (ignore body rates) unless rates are given.

        Raises ValueError on any non-finite value or a degenerate quaternion (nothing
        is sent; the caller decides). The quaternion is normalized, thrust clipped to
        [0, 1].
        """
        w, x, y, z = (float(v) for v in q_ned_frd)
        vals = [w, x, y, z, float(thrust_norm)]
        if body_rates_frd is not None:
            vals.extend(float(r) for r in body_rates_frd)
        if not _finite_all(vals):
            raise ValueError(f"non-finite attitude target refused: q={tuple(q_ned_frd)} thrust={thrust_norm} rates={body_rates_frd}")
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if n < 1e-6:
            raise ValueError("degenerate attitude quaternion refused")
        q = [w / n, x / n, y / n, z / n]
        thrust = min(1.0, max(0.0, float(thrust_norm)))
        if body_rates_frd is None:
            mask = ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE
            rr = pr = yr = 0.0
        else:
            mask = 0
            rr, pr, yr = (float(r) for r in body_rates_frd)
        return fast_pack(self.mav, mavlink.MAVLink_set_attitude_target_message, int(time_boot_ms) & 0xFFFFFFFF,
                         q[0], q[1], q[2], q[3], rr, pr, yr, thrust, self.target_system, self.target_component, mask,
                         signing=self.signing)

    def encode_setpoint(self, imu: ImuMsg, q_ned_frd: Sequence[float], thrust_norm: float) -> bytes:
        """The tick's SET_ATTITUDE_TARGET, stamped ``time_boot_ms = imu time_usec // 1000`` from the IMU
        sample's wire stamp (the lockstep contract with the SITL shim). Raises like
        :meth:`encode_attitude_target`."""
        return self.encode_attitude_target(imu.wire_time_usec // 1000, q_ned_frd, thrust_norm)

    def encode_debug_vect_at(self, imu: ImuMsg, name: str, xyz: Sequence[float]) -> bytes:
        """:meth:`encode_debug_vect` stamped with the IMU sample's wire stamp."""
        return self.encode_debug_vect(imu.wire_time_usec, name, xyz)

    def encode_command_long(self, cmd: CommandLong, confirmation: int = 0) -> bytes:
        p = [float(v) for v in cmd.params]
        for i, v in enumerate(p):
            if not (math.isfinite(v) or (i in cmd.nan_ok and math.isnan(v))):
                raise ValueError(f"non-finite COMMAND_LONG params refused: {cmd}")
        msg = self.mav.command_long_encode(
            self.target_system, self.target_component, cmd.command, confirmation & 0xFF, *p
        )
        return self._pack(msg)

    def encode_arm(self, arm: bool = True) -> bytes:
        return self.encode_command_long(cmd_arm(arm))

    def encode_takeoff(self, altitude_amsl_m: float) -> bytes:
        return self.encode_command_long(cmd_takeoff(altitude_amsl_m))

    def encode_timesync_reply(self, request: TimesyncMsg, now_ns: int) -> bytes:
        """Answer an FC's TIMESYNC request: tc1 = our clock (ns), ts1 echoed (PX4 uses the round trip)."""
        return self._pack(self.mav.timesync_encode(int(now_ns), int(request.ts1)))

    def encode_set_mode(self, main: int, sub: int = 0) -> bytes:
        return self.encode_command_long(cmd_set_mode(main, sub))

    def encode_set_message_interval(self, message_id: int, rate_hz: float) -> bytes:
        return self.encode_command_long(cmd_set_message_interval(message_id, rate_hz))

    def encode_heartbeat(self) -> bytes:
        msg = self.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mavlink.MAV_STATE_ACTIVE)
        return self._pack(msg)

    def encode_statustext(self, severity: int, text: str) -> bytes:
        raw = text.encode("ascii", errors="replace")[:STATUSTEXT_MAX_CHARS]
        msg = self.mav.statustext_encode(int(severity), raw)
        return self._pack(msg)

    def encode_status(self, st: StatusText) -> bytes:
        return self.encode_statustext(st.severity, st.text)

    def encode_debug_vect(self, time_usec: int, name: str, xyz: Sequence[float]) -> bytes:
        """DEBUG_VECT (250): a named 3-vector for ground stations (name up to 10 characters)."""
        x, y, z = (float(v) for v in xyz)
        if not _finite_all([x, y, z]):
            raise ValueError(f"non-finite DEBUG_VECT {name} refused")
        raw = name.encode("ascii", errors="replace")[:NAMED_VALUE_MAX_CHARS]
        return self._pack(self.mav.debug_vect_encode(raw, int(time_usec), x, y, z))

    def encode_named_value_float(self, time_boot_ms: int, name: str, value: float) -> bytes:
        if not math.isfinite(value):
            raise ValueError(f"non-finite NAMED_VALUE_FLOAT {name} refused")
        raw = name.encode("ascii", errors="replace")[:NAMED_VALUE_MAX_CHARS]
        msg = self.mav.named_value_float_encode(int(time_boot_ms) & 0xFFFFFFFF, raw, float(value))
        return self._pack(msg)
