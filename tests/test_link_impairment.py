"""Issue 12, a lossy link: ``sim.link`` impairment in the shim, lockstep that survives loss and
load, and a shim that does not outlive its parent."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from companion.config import CompanionConfig, load_scenario
from companion.evaluation.sim import SimOptions, run_sim
from scenario_schema import ConfigError
from sitl_shim.fc.impair import Channel, content_key, peek_time

ROOT = Path(__file__).resolve().parents[1]
HOVER = ROOT / "missions" / "hover.yaml"


def _scenario_with_link(tmp_path: Path, link: dict, base: Path = HOVER) -> Path:
    data = yaml.safe_load(base.read_text())
    data["vehicle"] = str((base.parent / data["vehicle"]).resolve())
    data.setdefault("sim", {})["link"] = link
    path = tmp_path / f"{base.stem}_link.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _fly(path: Path, out: Path, seed: int | None = None) -> dict:
    scenario, vehicle = load_scenario(path)
    return asyncio.run(run_sim(SimOptions(path, out, seed=seed, quiet=True), scenario, vehicle, CompanionConfig()))


def _shim_exit(out: Path) -> dict:
    for line in (out / "shim_events.jsonl").read_text().splitlines():
        ev = json.loads(line)
        if ev["event"] == "shim_exit":
            return ev
    raise AssertionError("no shim_exit event")


# ----------------------------------------------------------------------------- the pure module

def _frame(seq: int, msg_id: int, payload: bytes) -> bytes:
    body = bytes((0xFD, len(payload), 0, 0, seq, 1, 1, msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16)) + payload
    return body + bytes((seq, 0))  # the CRC does not matter to the impairment


def test_fate_depends_on_content_not_sequence_numbers() -> None:
    a = [_frame(i % 256, 105, (i * 1000).to_bytes(8, "little") + bytes(20)) for i in range(2000)]
    b = [_frame((i + 77) % 256, 105, (i * 1000).to_bytes(8, "little") + bytes(20)) for i in range(2000)]
    assert content_key(a[5]) == content_key(b[5]) and content_key(a[5]) != content_key(a[6])
    fates = []
    for frames in (a, b):
        ch = Channel(0.2, 0.0, 0.0, 0.0, seed=4, direction="to_client")
        fates.append([ch.submit(f, 0.0) for f in frames])
    assert fates[0] == fates[1]
    lost = fates[0].count(False) / len(a)
    assert 0.16 < lost < 0.24
    assert peek_time(a[7], 105) == 7000 and peek_time(a[7], 82) is None


def test_jitter_keeps_order_and_reorder_swaps_neighbours() -> None:
    ch = Channel(0.0, 0.030, 0.0, 0.0, seed=1, direction="from_client")
    sent = [_frame(0, 0, bytes([i])) for i in range(200)]
    got = []
    for i, d in enumerate(sent):
        ch.submit(d, i * 0.004)
        got += ch.due(i * 0.004)
    got += ch.due(10.0)
    assert got == sent and ch.stats.delayed > 100
    ch = Channel(0.0, 0.0, 0.5, 0.2, seed=1, direction="from_client")
    got = []
    for d in sent:
        ch.submit(d, 0.0)
        got += ch.due(0.0)
    assert sorted(set(got), key=got.index) != sent  # reordered
    assert set(got) <= set(sent) and ch.stats.duplicated > 0
    assert len(got) + ch.pending() == len(sent) + ch.stats.duplicated


# ----------------------------------------------------------------------------- schema

@pytest.mark.parametrize("link, field", [({"loss": 1.5}, "sim.link.loss"), ({"jitter_ms": -1}, "sim.link.jitter_ms"),
                                         ({"reorder": "lots"}, "sim.link.reorder"), ({"duplicate": float("nan")}, "sim.link.duplicate"),
                                         ({"los": 0.1}, "sim.link.los")])
def test_bad_link_options_are_rejected_in_one_line(tmp_path: Path, link: dict, field: str) -> None:
    path = _scenario_with_link(tmp_path, link)
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: {field}: "), msg


def test_link_options_default_to_a_perfect_link() -> None:
    scenario, _ = load_scenario(HOVER)
    assert (scenario.sim.link.loss, scenario.sim.link.jitter_ms, scenario.sim.link.reorder,
            scenario.sim.link.duplicate) == (0.0, 0.0, 0.0, 0.0)


# ----------------------------------------------------------------------------- closed loop

@pytest.mark.slow
def test_lockstep_mission_completes_at_15_percent_loss_without_waiting(tmp_path: Path) -> None:
    """Datagrams lost on purpose cost no wall time: the shim knows, moves on one IMU period (a lost
    HIGHRES_IMU is one the companion never answers) and records it."""
    path = _scenario_with_link(tmp_path, {"loss": 0.15})
    r = _fly(path, tmp_path / "lossy")
    assert r["mission_completed"] and r["success"], r["companion_end_reason"]
    ex = _shim_exit(tmp_path / "lossy")
    link = ex["link"]
    assert link["to_client"]["lost"] > 0.1 * link["to_client"]["datagrams"]
    assert link["from_client"]["lost"] > 0.1 * link["from_client"]["datagrams"]
    assert ex["lockstep_skipped"] > 0  # IMU samples lost on the way: one IMU period each, recorded
    assert ex["lockstep_timeouts"] == 0 and ex["lockstep_resends"] == 0  # never a wait for a lost datagram


@pytest.mark.slow
def test_same_seed_same_loss_same_outcome(tmp_path: Path) -> None:
    path = _scenario_with_link(tmp_path, {"loss": 0.1, "duplicate": 0.05})
    a, b = _fly(path, tmp_path / "a", seed=5), _fly(path, tmp_path / "b", seed=5)
    skip = {"wall_time_s", "realtime_factor", "companion_tick_us"}
    assert a["mission_completed"]
    assert {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}
    la, lb = _shim_exit(tmp_path / "a")["link"], _shim_exit(tmp_path / "b")["link"]
    assert la["to_client"]["lost"] > 0 and la["to_client"]["duplicated"] > 0
    # the same datagrams are lost up to the companion's last tick (the shim may run a few more)
    assert abs(la["to_client"]["lost"] - lb["to_client"]["lost"]) <= 2


def _setpoint_client(port: int, seconds: float, ignore_every: int) -> tuple[int, int]:
    """Answer each HIGHRES_IMU with a tagged SET_ATTITUDE_TARGET except every ``ignore_every``-th
    datagram that carries one (as if it were lost on the way). Returns (imu datagrams, ignored)."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import common as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(0.5)
    s.sendto(mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav), ("127.0.0.1", port))
    n = ignored = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            data, addr = s.recvfrom(65535)
        except socket.timeout:
            continue
        t_us = peek_time(data, 105)
        if t_us is None:
            continue
        n += 1
        if n % ignore_every == 0:
            ignored += 1
            continue
        sp = mav.set_attitude_target_encode(t_us // 1000, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 0.0)
        s.sendto(sp.pack(mav), addr)
    s.close()
    return n, ignored


@pytest.mark.slow
def test_lockstep_resends_a_lost_imu_sample_after_a_short_timeout(tmp_path: Path) -> None:
    """A datagram lost outside the shim's knowledge: the shim resends after LOCKSTEP_RESEND_S
    (0.2 s), sim time does not move, and nothing waits anywhere near a second."""
    out = tmp_path / "shim"
    proc = subprocess.Popen([sys.executable, "-m", "sitl_shim", str(HOVER), "--bind", "127.0.0.1:0",
                             "--out", str(out), "--time-limit", "30"], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        port = json.loads(proc.stdout.readline())["port"]
        n, ignored = _setpoint_client(port, 4.0, ignore_every=10)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(10)
    ex = _shim_exit(out)
    assert ignored >= 5
    assert ex["lockstep_resends"] >= ignored - 1 and ex["lockstep_timeouts"] == 0
    assert ex["lockstep_wait_s"] < 0.22 * ex["lockstep_resends"] + 1.0  # 0.2 s per loss, not 1 s
    assert ex["reason"] == "stopped"


def test_shim_exits_when_its_parent_is_killed(tmp_path: Path) -> None:
    parent = textwrap.dedent(f"""
        import os, subprocess, sys, time
        child = subprocess.Popen([sys.executable, "-m", "sitl_shim", {str(HOVER)!r}, "--bind", "127.0.0.1:0",
                                  "--parent-pid", str(os.getpid())], stdout=subprocess.DEVNULL)
        print(child.pid, flush=True)
        time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, "-c", parent], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    shim_pid = int(p.stdout.readline())
    time.sleep(2.0)  # the shim is up (pybullet loaded) and waiting for a client
    assert _alive(shim_pid)
    p.send_signal(signal.SIGKILL)
    p.wait()
    t0 = time.monotonic()
    while _alive(shim_pid) and time.monotonic() - t0 < 5.0:
        time.sleep(0.05)
    gone_s = time.monotonic() - t0
    if _alive(shim_pid):
        os.kill(shim_pid, signal.SIGKILL)
    # promptly, not after the parent's 60 s: the shim polls every PARENT_POLL_S (0.1 s) and has PR_SET_PDEATHSIG;
    # its shutdown (pybullet, the run's files) took 1.03 s beside a 2-worker campaign, so 3 s, not 1
    assert gone_s < 3.0, gone_s


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
