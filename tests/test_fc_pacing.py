"""FcPacing: is the FC's clock the wall clock's? (companion.mission.watchdog)

The silence watch judges the IMU's silence on the wall clock only for a wall-paced FC, so calling a
real FC not wall-paced leaves its outages unjudged until it speaks again (a CI failure: a busy
machine delayed a burst of the in-process fake FC's samples, and the spread of fc - wall passed the
jitter bound)."""

import random

from companion.mission.watchdog import FcPacing

RATE_HZ = 250.0


def feed(p: FcPacing, seconds: float, *, speed: float = 1.0, delay=lambda k, wall: 0.0, t0: float = 0.0,
         fc0: float = 100.0) -> list[bool]:
    """Samples every 4 ms of FC time; the FC's clock runs ``speed`` times the wall clock; each
    sample is read ``delay(k, wall)`` s late. Returns the verdict after each sample."""
    out = []
    n = int(seconds * RATE_HZ)
    for k in range(n):
        wall_sent = t0 + k / RATE_HZ / speed
        fc = fc0 + k / RATE_HZ
        out.append(p.update(wall_sent + delay(k, wall_sent), fc))
    return out


def test_wall_paced_fc_is_recognised_after_three_windows():
    p = FcPacing()
    v = feed(p, 5.0)
    assert not any(v[: int(2.9 * RATE_HZ)])  # not before three windows are seen
    assert all(v[int(3.1 * RATE_HZ):])


def test_delayed_bursts_do_not_make_a_real_fc_look_unpaced():
    """A wall-paced FC read by a busy companion: every 0.7 s a 80 ms stall, its samples read at once
    when it ends (the offset's spread is 80 ms), and random 0-10 ms latency besides."""
    rng = random.Random(3)

    def delay(k, wall):
        ph = wall % 0.7
        return (0.08 - ph if ph < 0.08 else 0.0) + rng.uniform(0.0, 0.01)

    p = FcPacing()
    v = feed(p, 10.0, delay=delay)
    assert all(v[int(3.5 * RATE_HZ):])


def test_sped_up_or_slowed_lockstep_simulator_is_not_wall_paced():
    for speed in (1.2, 0.8, 3.0, 0.3):
        p = FcPacing()
        assert not any(feed(p, 8.0, speed=speed)), speed


def test_small_rate_error_passes_and_large_fails():
    assert feed(FcPacing(), 6.0, speed=1.01)[-1]  # 10 ms/s of drift: within the 30 ms bound
    assert not feed(FcPacing(), 6.0, speed=1.05)[-1]


def test_fc_speeding_up_is_dropped_within_the_window():
    """Wall-paced for 4 s, then the FC's clock jumps 50 ms ahead: dropped at that sample, not at the
    window's end."""
    p = FcPacing()
    assert feed(p, 4.0)[-1]
    n = int(4.0 * RATE_HZ)
    assert p.update(n / RATE_HZ, 100.0 + n / RATE_HZ + 0.05) is False


def test_nan_is_ignored_and_reset_forgets():
    p = FcPacing()
    assert feed(p, 4.0)[-1]
    assert p.update(4.1, float("nan")) is True
    p.reset()
    assert p.update(4.2, 104.2) is False
