"""ARM's judgements: the doubling back-off between ARM_DISARM commands, and whether the FC's
estimator allows arming yet. PX4 answers ARM with TEMPORARILY_REJECTED until EKF2 has converged
(commander ``Commander.cpp``, arming checks); the companion waits for ESTIMATOR_STATUS to say
attitude, velocity and local position are valid, or for estimator_wait_s without one (the FC's own
arming checks decide), then sends ARM_DISARM, re-sent with a doubling back-off (command_retry_s up
to arm_retry_max_s) while the FC rejects it. PX4 disarms itself after COM_DISARM_PRFLT (10 s) armed
on the ground."""

from __future__ import annotations

from companion.telemetry import TelemetryStore

ARM_GO = "go"  # the estimate is valid: ARM when due
ARM_WAIT = "wait"  # wait (for an ESTIMATOR_STATUS, or for EKF2: PX4 would reject the arming)
ARM_UNREPORTED = "unreported"  # no ESTIMATOR_STATUS within estimator_wait_s: the FC's own checks decide


def arm_back_off_s(retry_s: float, max_s: float, doublings: int) -> float:
    """The wait in s before the next ARM: ``retry_s`` doubled ``doublings`` times (none if < 0), at most ``max_s``."""
    return min(max_s, retry_s * 2.0 ** max(0, doublings))


def arm_estimator_gate(store: TelemetryStore, since_s: float, wait_s: float) -> str:
    """ARM_GO, ARM_WAIT or ARM_UNREPORTED, ``since_s`` after ARM began (``wait_s``: estimator_wait_s)."""
    if store.estimator is None:
        return ARM_WAIT if since_s < wait_s else ARM_UNREPORTED
    return ARM_GO if store.estimator.valid_for_flight() else ARM_WAIT
