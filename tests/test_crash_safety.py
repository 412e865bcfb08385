"""Crash safety: what a hard kill of the companion leaves on disk.

- ticks.csv and events.jsonl reach the file within 50 ms of wall time (companion.io.runlog), so a
  SIGKILL loses at most ~50 ms of ticks;
- mavlink.tlog keeps only whole, CRC-valid frames (companion.io.link.TlogWriter) and counts what it
  dropped, so pymavlink reads it to its end even when the link carried garbage.

The end-to-end test flies ``python -m sitl_shim --realtime`` and ``companion run`` through a small
UDP proxy (this process) that records every HIGHRES_IMU it hands the companion and injects
malformed datagrams (random bytes, truncated and bit-flipped copies of real ones) toward it, then
SIGKILLs ``companion run`` in flight. Lost ticks: FC time of the last HIGHRES_IMU handed over before
the kill minus the last row of ticks.csv (an upper bound: the companion may not have read the last
ones). About 10 s of wall time. ``tests/bench_crash.py`` repeats it and reports the distribution.
"""

from __future__ import annotations

import asyncio
import json
import os
import random
import selectors
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from companion.io import codec as C
from companion.io.link import TlogWriter, _frame_specs, whole_frames
from companion.io.runlog import RunLog

ROOT = Path(__file__).resolve().parents[1]
MSG_HIGHRES_IMU, MSG_SET_ATTITUDE_TARGET = 105, 82
LOST_TICKS_MAX_S = 0.100  # the target

# the hover mission with an estimator that is ready at once: in OFFBOARD within a few seconds
FAST_HOVER = """name: crash_hover
vehicle: {vehicle}
start: {{position_m: [0.0, 0.0], yaw_deg: 0}}
mission:
  takeoff_altitude_m: 1.5
  waypoints:
    - {{position_m: [0.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 30.0}}
sim:
  time_limit_s: 60
  seed: 3
  estimator: {{ready_after_s: [0.5, 0.5]}}
"""


# --------------------------------------------------------------------------- tlog: whole valid frames only


def _frames() -> list[bytes]:
    codec = C.Codec(system_id=1, component_id=1, target_system=1, target_component=191)
    mav = codec.mav
    out = []
    for k in range(50):
        out.append(mav.highres_imu_encode(1_000_000 + 4000 * k, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 0, 0, 0, 0, 0, 0,
                                          0x1FF).pack(mav))
        out.append(mav.attitude_quaternion_encode(1000 + 4 * k, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav))
    out.append(mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav))
    return out


def _read_tlog(path: Path) -> tuple[dict[str, int], int, int, int]:
    """pymavlink's own reading of a tlog: message counts by type (sequential reading), bytes
    consumed, file size, and the number of records in the mmap index MAVExplorer uses."""
    from pymavlink import mavutil

    counts: dict[str, int] = {}
    mlog = mavutil.mavlink_connection(str(path), dialect="common")
    while True:
        m = mlog.recv_msg()
        if m is None:
            break
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    consumed = mlog.f.tell()
    indexed = sum(mlog.counts.values())
    mlog.close()
    return counts, consumed, path.stat().st_size, indexed


def test_whole_frames_resyncs_and_counts_dropped_bytes() -> None:
    specs = _frame_specs()
    good = _frames()
    rnd = random.Random(1)
    garbage = bytes([0xFD]) + bytes(rnd.randrange(256) for _ in range(40))
    flipped = bytearray(good[0])
    flipped[15] ^= 0x10
    truncated = good[1][:-5]
    data = b"xx" + good[0] + garbage + good[1] + bytes(flipped) + good[2] + truncated
    frames, dropped = whole_frames(data, specs)
    assert frames == [good[0], good[1], good[2]]
    assert dropped == 2 + len(garbage) + len(flipped) + len(truncated)
    assert whole_frames(good[3], specs) == ([good[3]], 0)


def test_tlog_keeps_only_valid_frames_and_pymavlink_reads_it_to_the_end(tmp_path: Path) -> None:
    good = _frames()
    rnd = random.Random(7)
    tlog = TlogWriter(tmp_path / "mavlink.tlog")
    dropped = 0
    for i, frame in enumerate(good):
        tlog.write(frame)
        bad = [bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 80))),  # random bytes
               frame[: rnd.randrange(1, len(frame))]]  # truncated
        flip = bytearray(frame)
        flip[rnd.randrange(1, len(flip))] ^= 1 << rnd.randrange(8)
        bad.append(bytes(flip))  # one bit flipped
        for b in bad:
            _, d = whole_frames(b, tlog._specs)
            dropped += d
            tlog.write(b)
    tlog.close()
    assert tlog.dropped_bytes == dropped > 0
    assert tlog.frames == len(good)
    counts, consumed, size, indexed = _read_tlog(tmp_path / "mavlink.tlog")
    assert indexed == sum(counts.values())  # the mmap index MAVExplorer uses agrees
    assert counts.get("BAD_DATA", 0) == 0
    assert counts["HIGHRES_IMU"] == 50 and counts["ATTITUDE_QUATERNION"] == 50 and counts["HEARTBEAT"] == 1
    assert consumed == size == sum(8 + len(f) for f in good)


def test_tlog_records_reach_the_file_within_50_ms(tmp_path: Path) -> None:
    async def body() -> None:
        tlog = TlogWriter(tmp_path / "mavlink.tlog")
        frame = _frames()[0]
        tlog.write(frame)
        assert (tmp_path / "mavlink.tlog").stat().st_size == 0  # buffered
        await asyncio.sleep(0.1)
        assert (tmp_path / "mavlink.tlog").stat().st_size == 8 + len(frame)
        tlog.close()

    asyncio.run(body())


def test_ticks_reach_the_file_within_50_ms_without_more_ticks(tmp_path: Path) -> None:
    """Rows are flushed by a timer on the event loop: also when no further tick comes (a silent link)."""
    from companion.core import TickDiag

    async def body() -> None:
        log = RunLog(tmp_path)
        for k in range(5):
            log.tick(TickDiag(t_fc_s=0.004 * k, phase="HOVER"), 50.0)
        await asyncio.sleep(0.1)
        rows = (tmp_path / "ticks.csv").read_text().splitlines()
        assert len(rows) == 1 + 5
        log.close()

    asyncio.run(body())


# --------------------------------------------------------------------------- end to end: SIGKILL of companion run


class Proxy(threading.Thread):
    """UDP proxy between the shim (side ``fc``) and the companion (side ``comp``). Records the FC
    time of every HIGHRES_IMU handed to the companion and of every SET_ATTITUDE_TARGET it sends;
    every ``inject_every``-th datagram toward the companion is followed by malformed ones."""

    def __init__(self, companion_port: int, inject_every: int = 10, seed: int = 0):
        super().__init__(daemon=True)
        self.comp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.comp.bind(("127.0.0.1", 0))
        self.fc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.fc.bind(("127.0.0.1", 0))
        self.companion_addr = ("127.0.0.1", companion_port)
        self.shim_addr: tuple[str, int] | None = None
        self.inject_every = inject_every
        self.rnd = random.Random(seed)
        self.specs = _frame_specs()
        self.lock = threading.Lock()
        self.last_imu_s: float | None = None
        self.imu_handed = 0
        self.setpoints = 0
        self.last_setpoint_s: float | None = None
        self.injected_bytes = 0
        self._halt = threading.Event()

    @property
    def fc_port(self) -> int:
        return self.fc.getsockname()[1]

    def _malformed(self, data: bytes) -> list[bytes]:
        rnd = self.rnd
        flip = bytearray(data)
        flip[rnd.randrange(1, len(flip))] ^= 1 << rnd.randrange(8)
        return [bytes([0xFD]) + bytes(rnd.randrange(256) for _ in range(rnd.randrange(5, 120))),
                data[: rnd.randrange(1, len(data))], bytes(flip)]

    def run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.comp, selectors.EVENT_READ)
        sel.register(self.fc, selectors.EVENT_READ)
        n = 0
        while not self._halt.is_set():
            for key, _ in sel.select(timeout=0.05):
                try:
                    data, addr = key.fileobj.recvfrom(65536)  # type: ignore[union-attr]
                except OSError:
                    continue
                if key.fileobj is self.fc:  # shim -> companion
                    self.shim_addr = addr
                    frames, _ = whole_frames(data, self.specs)
                    imu = [f for f in frames if f[0] == 0xFD and f[7] == MSG_HIGHRES_IMU]
                    with self.lock:
                        for f in imu:
                            self.last_imu_s = struct.unpack_from("<Q", f + bytes(8), 10)[0] * 1e-6
                            self.imu_handed += 1
                    self.comp.sendto(data, self.companion_addr)
                    n += 1
                    if self.inject_every and n % self.inject_every == 0:
                        for bad in self._malformed(data):
                            # a truncated or bit-flipped copy of a datagram of several frames still
                            # holds whole valid ones (duplicates): they count as handed over
                            valid, dropped = whole_frames(bad, self.specs)
                            with self.lock:
                                self.imu_handed += sum(1 for f in valid if f[0] == 0xFD and f[7] == MSG_HIGHRES_IMU)
                            self.injected_bytes += dropped
                            self.comp.sendto(bad, self.companion_addr)
                else:  # companion -> shim
                    frames, _ = whole_frames(data, self.specs)
                    with self.lock:
                        for f in frames:
                            if f[0] == 0xFD and f[7] == MSG_SET_ATTITUDE_TARGET:
                                self.setpoints += 1
                                self.last_setpoint_s = struct.unpack_from("<I", f + bytes(4), 10)[0] * 1e-3
                    if self.shim_addr is not None:
                        self.fc.sendto(data, self.shim_addr)

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2)
        self.comp.close()
        self.fc.close()


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def last_complete_tick_s(ticks_csv: Path) -> tuple[float | None, int]:
    """FC time of the last whole row of ticks.csv, and the number of whole rows."""
    lines = ticks_csv.read_text().split("\n")
    whole = [ln for ln in lines[1:-1] if ln]  # the part after the last newline is not a whole row
    if not whole:
        return None, 0
    return float(whole[-1].split(",", 1)[0]), len(whole)


def kill_run(tmp: Path, *, kill_at_fc_s: float = 6.0, seed: int = 0, inject_every: int = 10,
             timeout_s: float = 60.0, code_root: Path = ROOT) -> dict[str, Any]:
    """Fly the fast hover with ``companion run`` against the realtime shim through the proxy,
    SIGKILL the companion once the FC clock passes ``kill_at_fc_s`` (6 s: climbing or hovering
    in OFFBOARD), and measure what is on disk. ``code_root``: the tree whose shim and companion fly
    (another checkout, to measure the code before a change)."""
    scen = tmp / "crash_hover.yaml"
    scen.write_text(FAST_HOVER.format(vehicle=ROOT / "config" / "x8_coaxial.yaml"))
    out = tmp / "run"
    env = dict(os.environ, PYTHONPATH=str(code_root))
    comp_port = _free_udp_port()
    proxy = Proxy(comp_port, inject_every=inject_every, seed=seed)
    proxy.start()
    shim = subprocess.Popen([sys.executable, "-m", "sitl_shim", str(scen), "--realtime", "--bind", "127.0.0.1:0",
                             "--target", f"127.0.0.1:{proxy.fc_port}", "--out", str(tmp / "shim")],
                            cwd=code_root, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    comp = None
    try:
        ready = json.loads(shim.stdout.readline())  # type: ignore[union-attr]
        proxy.shim_addr = ("127.0.0.1", int(ready["port"]))
        comp = subprocess.Popen([sys.executable, "-m", "companion.cli", "run", str(scen), "--listen",
                                 f"127.0.0.1:{comp_port}", "--out", str(out)], cwd=code_root, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            time.sleep(0.01)
            with proxy.lock:
                if proxy.setpoints and (proxy.last_imu_s or 0.0) >= kill_at_fc_s:
                    break
            assert comp.poll() is None, "companion run ended before the kill"
        else:
            raise AssertionError("the FC clock did not reach the kill time with setpoints flowing")
        # a random moment within one flush period, so the measurement is not phase-locked to the timer
        time.sleep(random.Random(seed).uniform(0.0, 0.05))
        with proxy.lock:
            os.kill(comp.pid, signal.SIGKILL)
            last_imu_s, imu_handed = proxy.last_imu_s, proxy.imu_handed
            last_sp_s, setpoints = proxy.last_setpoint_s, proxy.setpoints
        comp.wait(timeout=10)
    finally:
        if comp is not None and comp.poll() is None:
            comp.kill()
        shim.send_signal(signal.SIGINT)
        try:
            shim.wait(timeout=15)
        except subprocess.TimeoutExpired:
            shim.kill()
        proxy.stop()
    last_row_s, rows = last_complete_tick_s(out / "ticks.csv")
    try:
        counts, consumed, size, indexed = _read_tlog(out / "mavlink.tlog")
        tlog_error = None
    except Exception as e:  # noqa: BLE001 - a tlog pymavlink cannot read
        counts, consumed, size, indexed = {}, None, (out / "mavlink.tlog").stat().st_size, None
        tlog_error = f"{type(e).__name__}: {e}"
    events = [json.loads(ln) for ln in (out / "events.jsonl").read_text().splitlines() if ln.strip()]
    return {"imu_handed": imu_handed, "last_imu_s": last_imu_s, "last_setpoint_s": last_sp_s,
            "setpoints_seen": setpoints, "tick_rows": rows, "last_row_s": last_row_s,
            "lost_ticks_ms": None if last_row_s is None else round(1e3 * (last_imu_s - last_row_s), 1),
            "lost_after_setpoint_ms": None if last_row_s is None or last_sp_s is None
            else round(1e3 * (last_sp_s - last_row_s), 1),
            "tlog_counts": counts, "tlog_bytes_read": consumed, "tlog_size": size, "tlog_error": tlog_error,
            "tlog_records_sequential": sum(counts.values()), "tlog_records_indexed": indexed,
            "injected_bytes": proxy.injected_bytes, "events": len(events),
            "event_kinds": sorted({e.get("kind") for e in events}),
            "phase_at_kill": next((e.get("text") for e in reversed(events) if e.get("kind") == "phase"), None)}


@pytest.mark.slow
def test_sigkill_of_companion_run_loses_at_most_100_ms_and_the_tlog_reads_to_its_end(tmp_path: Path) -> None:
    r = kill_run(tmp_path)
    assert r["last_row_s"] is not None and r["tick_rows"] > 1000
    assert r["lost_ticks_ms"] <= 1e3 * LOST_TICKS_MAX_S, r
    # the tlog: pymavlink reads every record to the end of the file, no BAD_DATA although the link
    # carried malformed datagrams; the IMU records it holds are the ones handed over, but for the
    # unflushed tail (<= 50 ms at 250 Hz, with a margin)
    assert r["injected_bytes"] > 0
    assert r["tlog_counts"].get("BAD_DATA", 0) == 0, r
    assert r["tlog_bytes_read"] == r["tlog_size"], r
    assert r["tlog_records_indexed"] == r["tlog_records_sequential"], r
    assert 0 <= r["imu_handed"] - r["tlog_counts"]["HIGHRES_IMU"] <= 40, r
    assert "phase" in r["event_kinds"]
