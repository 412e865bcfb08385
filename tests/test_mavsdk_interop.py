"""Interop: a real MAVLink client (MAVSDK, native ctypes binding, mavsdk>=4) against the SITL shim.

MAVSDK listens on a free UDP port, the shim runs in realtime mode and announces itself there
(HEARTBEAT to ``--target``), and the test checks what a ground station sees through MAVSDK's
own plugins: discovery as a PX4 multicopter autopilot, attitude (ATTITUDE_QUATERNION /
ATTITUDE), IMU (HIGHRES_IMU), local position (LOCAL_POSITION_NED), flight mode (HEARTBEAT
custom_mode), and arm / disarm through ``Action`` with the armed flag coming back in HEARTBEAT.

Uses MAVSDK's synchronous API with callback subscriptions; every wait has a timeout so a
failure is an assertion, not a hang. Skipped only if the native MAVSDK library cannot be
loaded on this machine.
"""

from __future__ import annotations

import json
import math
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "missions" / "demo.yaml"

TEST_BUDGET_S = 30.0  # whole test, wall clock
DISCOVERY_TIMEOUT_S = 12.0  # includes the shim's startup (pybullet world load)
STREAM_TIMEOUT_S = 4.0
ARM_TIMEOUT_S = 5.0
ESTIMATOR_READY_TIMEOUT_S = 12.0  # the shim's estimator converges 5-8 s after boot (PX4 SITL: 5-15 s)
G = 9.80665


def _load_mavsdk():
    """Import the native MAVSDK binding; skip only if its shared library cannot load."""
    try:
        import mavsdk  # noqa: F401  (loads libcmavsdk via ctypes)
    except OSError as e:
        pytest.skip(f"MAVSDK native library cannot be loaded: {e}")
    except Exception as e:  # mavsdk.exceptions.LibraryNotFoundError wraps the loader's OSError
        if type(e).__name__ == "LibraryNotFoundError":
            pytest.skip(f"MAVSDK native library cannot be loaded: {e}")
        raise
    import mavsdk
    from mavsdk.plugins.action import Action, ActionResult
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    return mavsdk, Action, ActionResult, Telemetry, FlightMode


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Latest:
    """Thread-safe holder for the latest sample of a MAVSDK subscription."""

    def __init__(self, name: str, predicate=None):
        self.name = name
        self.predicate = predicate
        self.value = None
        self.count = 0
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)

    def __call__(self, value, _user_data=None):  # MAVSDK callback thread
        with self._cond:
            self.value = value
            self.count += 1
            self._cond.notify_all()

    def wait(self, timeout_s: float, predicate=None, min_count: int = 1):
        pred = predicate or self.predicate or (lambda v: True)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not (self.count >= min_count and pred(self.value)):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)
            return self.value


class _Shim:
    """The shim as a subprocess: ready line parsed from stdout, stderr kept in a file."""

    def __init__(self, target_port: int, out_dir: Path):
        self.out_dir = out_dir
        self.stderr_path = out_dir / "shim_stderr.txt"
        self._stderr = open(self.stderr_path, "wb")
        self.lines: "queue.Queue[str]" = queue.Queue()
        self.stdout_log: list[str] = []
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl_shim", str(SCENARIO), "--realtime",
             "--target", f"127.0.0.1:{target_port}", "--bind", "127.0.0.1:0", "--out", str(out_dir)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=self._stderr, stdin=subprocess.DEVNULL, env=env,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for raw in self.proc.stdout:
            line = raw.decode(errors="replace").rstrip("\n")
            self.stdout_log.append(line)
            self.lines.put(line)

    def wait_ready(self, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"shim printed no ready event within {timeout_s} s\n{self.diagnostics()}")
            try:
                line = self.lines.get(timeout=min(remaining, 0.2))
            except queue.Empty:
                if self.proc.poll() is not None:
                    raise AssertionError(f"shim exited with code {self.proc.returncode} before ready\n"
                                         f"{self.diagnostics()}")
                continue
            try:
                ev = json.loads(line)
            except ValueError:
                continue  # e.g. pybullet's build-time banner
            if isinstance(ev, dict) and ev.get("event") == "ready":
                return ev

    def diagnostics(self) -> str:
        try:
            if not self._stderr.closed:
                self._stderr.flush()
            err = self.stderr_path.read_text(errors="replace")[-4000:]
        except OSError:
            err = "<unreadable>"
        return "shim stdout:\n  " + "\n  ".join(self.stdout_log[-20:]) + "\nshim stderr (tail):\n" + err

    def stop(self) -> int | None:
        """SIGINT (clean exit, ground truth flushed), then SIGKILL if it does not end."""
        p = self.proc
        try:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=5.0)
        finally:
            self._reader.join(timeout=2.0)
            if p.stdout:
                p.stdout.close()
            self._stderr.close()
        return p.returncode


def _tilt_deg(q) -> float:
    """Angle between body down and NED down for quaternion (w, x, y, z)."""
    w, x, y, z = q
    r33 = 1.0 - 2.0 * (x * x + y * y)
    return math.degrees(math.acos(max(-1.0, min(1.0, r33))))


def test_mavsdk_discovers_streams_and_arms_the_shim(tmp_path):
    mavsdk, Action, ActionResult, Telemetry, FlightMode = _load_mavsdk()
    t_start = time.monotonic()
    port = _free_udp_port()

    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    sdk = mavsdk.Mavsdk(config)
    shim = None
    rc = None
    telemetry = action = system = None
    try:
        sdk.add_any_connection_with_handle(f"udpin://127.0.0.1:{port}")  # raises on failure

        shim = _Shim(port, tmp_path)
        ready = shim.wait_ready(DISCOVERY_TIMEOUT_S)
        assert ready.get("lockstep") is False, ready

        # ---------------------------------------------------------------- discovery
        remaining = DISCOVERY_TIMEOUT_S - (time.monotonic() - t_start)
        system = sdk.first_autopilot(max(1.0, remaining))
        assert system is not None, (f"MAVSDK found no autopilot on udpin://127.0.0.1:{port} "
                                    f"within {DISCOVERY_TIMEOUT_S} s\n{shim.diagnostics()}")
        assert system.is_connected()
        assert system.has_autopilot()
        assert system.get_system_id() == 1
        assert system.autopilot_type() == mavsdk.Autopilot.PX4, system.autopilot_type()
        assert system.vehicle_type() == mavsdk.Vehicle.MULTICOPTER, system.vehicle_type()
        assert 1 in system.component_ids(), system.component_ids()

        telemetry = Telemetry(system)
        action = Action(system)

        quat = _Latest("attitude_quaternion")
        euler = _Latest("attitude_euler")
        imu = _Latest("imu")
        pv = _Latest("position_velocity_ned")
        armed = _Latest("armed")
        mode = _Latest("flight_mode")
        telemetry.subscribe_attitude_quaternion(quat)
        telemetry.subscribe_attitude_euler(euler)
        telemetry.subscribe_imu(imu)
        telemetry.subscribe_position_velocity_ned(pv)
        telemetry.subscribe_armed(armed)
        telemetry.subscribe_flight_mode(mode)

        def got(stream: _Latest, min_count: int = 3, predicate=None):
            v = stream.wait(STREAM_TIMEOUT_S, predicate=predicate, min_count=min_count)
            assert v is not None, (f"no {stream.name} telemetry (got {stream.count} samples, last "
                                   f"{stream.value}) within {STREAM_TIMEOUT_S} s\n{shim.diagnostics()}")
            return v

        # ---------------------------------------------------------------- attitude
        q = got(quat)
        qv = (q.w, q.x, q.y, q.z)
        assert all(math.isfinite(c) for c in qv), qv
        assert abs(math.sqrt(sum(c * c for c in qv)) - 1.0) < 1e-3, qv
        assert _tilt_deg(qv) < 5.0, f"not level on the floor: tilt {_tilt_deg(qv):.2f} deg, q={qv}"
        e = got(euler)
        assert abs(e.roll_deg) < 5.0 and abs(e.pitch_deg) < 5.0, (e.roll_deg, e.pitch_deg, e.yaw_deg)
        assert math.isfinite(e.yaw_deg)

        # ---------------------------------------------------------------- IMU (HIGHRES_IMU)
        s = got(imu)
        a, w = s.acceleration_frd, s.angular_velocity_frd
        acc = (a.forward_m_s2, a.right_m_s2, a.down_m_s2)
        gyro = (w.forward_rad_s, w.right_rad_s, w.down_rad_s)
        assert all(math.isfinite(c) for c in acc + gyro), (acc, gyro)
        assert abs(acc[2] + G) < 0.6, f"specific force z should be about -g at rest, got {acc}"
        assert abs(acc[0]) < 1.0 and abs(acc[1]) < 1.0, acc
        assert max(abs(c) for c in gyro) < 0.2, gyro

        # ---------------------------------------------------------------- LOCAL_POSITION_NED
        p = got(pv)
        pos = (p.position.north_m, p.position.east_m, p.position.down_m)
        vel = (p.velocity.north_m_s, p.velocity.east_m_s, p.velocity.down_m_s)
        assert all(math.isfinite(c) for c in pos + vel), (pos, vel)
        assert abs(pos[0]) < 0.5 and abs(pos[1]) < 0.5, f"not near the scenario start (0, 0): {pos}"
        assert -1.0 < pos[2] < 0.1, f"resting on the floor, down should be a few dm negative: {pos}"
        assert max(abs(c) for c in vel) < 0.3, vel

        # ---------------------------------------------------------------- state before arming
        assert got(armed, min_count=1) is False, "vehicle reports armed before any arm command"
        m = got(mode, min_count=1)
        assert m == FlightMode.HOLD, f"PX4 AUTO.LOITER should read as HOLD, got {m!r}"

        # ---------------------------------------------------------------- arm
        # like PX4, the shim refuses to arm (TEMPORARILY_REJECTED, "Preflight Fail: ekf2 missing
        # data", MAVSDK's COMMAND_DENIED) until its estimator has converged, a few seconds after
        # boot (sim.estimator.ready_after_s): retry, as one does with a real PX4
        arm_deadline = time.monotonic() + ESTIMATOR_READY_TIMEOUT_S
        while True:
            arm_result = _Latest("arm result")
            action.arm_async(arm_result)
            r = arm_result.wait(ARM_TIMEOUT_S)
            assert r is not None, f"no answer to arm within {ARM_TIMEOUT_S} s\n{shim.diagnostics()}"
            if r != ActionResult.COMMAND_DENIED or time.monotonic() > arm_deadline:
                break
            time.sleep(0.5)
        assert r == ActionResult.SUCCESS, f"arm failed: {r!r}\n{shim.diagnostics()}"
        a_true = armed.wait(STREAM_TIMEOUT_S, predicate=lambda v: v is True)
        assert a_true is True, f"armed telemetry did not become true (last {armed.value})\n{shim.diagnostics()}"
        assert telemetry.armed() is True

        # ---------------------------------------------------------------- disarm (on the ground)
        disarm_result = _Latest("disarm result")
        action.disarm_async(disarm_result)
        r = disarm_result.wait(ARM_TIMEOUT_S)
        assert r is not None, f"no answer to disarm within {ARM_TIMEOUT_S} s\n{shim.diagnostics()}"
        assert r == ActionResult.SUCCESS, f"disarm failed: {r!r}\n{shim.diagnostics()}"
        a_false = armed.wait(STREAM_TIMEOUT_S, predicate=lambda v: v is False)
        assert a_false is False, f"armed telemetry did not become false (last {armed.value})"

        # still streaming after the command exchange
        n = imu.count
        assert imu.wait(2.0, min_count=n + 5) is not None, "IMU stream stopped after arm/disarm"

        assert shim.proc.poll() is None, f"shim died during the test\n{shim.diagnostics()}"
        elapsed = time.monotonic() - t_start
        assert elapsed < TEST_BUDGET_S, f"interop test took {elapsed:.1f} s (budget {TEST_BUDGET_S} s)"
    finally:
        # MAVSDK first (plugins, system, instance), so nothing calls back into a dying peer.
        for obj in (telemetry, action, system):
            if obj is not None:
                obj.destroy()
        sdk.destroy()
        config.destroy()
        rc = shim.stop() if shim is not None else None
    # reached only if the test body passed: the shim must also end cleanly on SIGINT
    assert rc == 0, f"shim exit code {rc} after SIGINT\n{shim.diagnostics()}"
    assert any('"event": "exit"' in line for line in shim.stdout_log), shim.diagnostics()
