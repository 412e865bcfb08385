"""Bad input, every command that reads files: exit code 2 and one line on stderr naming the file,
the field and what is wrong (no traceback).

Commands: ``companion check / sim / run / sweep / plot`` and ``sitl-shim``. Each bad scenario is fed
to every command that reads a scenario (the sweep through a suite naming it), each bad vehicle
through a scenario naming it, each bad companion settings file to every command that takes
``--config`` (the sweep through the suite's ``companion_config``). In-process through the CLIs'
``main`` with the file descriptors captured (so C-level output would count too); a few cases also
through the real entry points in a subprocess. A few seconds in all: nothing flies.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest
import yaml

from companion.cli import main as companion_main
from sitl_shim.cli import main as shim_main

ROOT = Path(__file__).resolve().parents[1]
X8 = ROOT / "config" / "x8_coaxial.yaml"

SCENARIO = """name: t
vehicle: {vehicle}
world:
  walls:
    - {{name: w1, position_m: [5.0, 0.0], yaw_deg: 90, length_m: 4.0, height_m: 3.0, thickness_m: 0.2}}
  cylinders:
    - {{name: pole, position_m: [0.0, 4.0, -1.5], radius_m: 0.2, length_m: 3.0}}
start: {{position_m: [0.0, 0.0], yaw_deg: 0}}
mission:
  takeoff_altitude_m: 1.5
  contact_policy: slide
  waypoints:
    - {{position_m: [2.0, 0.0, -1.5], speed_m_s: 0.5}}
    - {{position_m: [2.0, 1.0, -1.5], speed_m_s: 0.5}}
sim:
  time_limit_s: 10
"""

BINARY = bytes(range(128, 256)) * 3  # not UTF-8


def _scenario_text(vehicle: Path = X8) -> str:
    return SCENARIO.format(vehicle=vehicle)


def _vehicle_with(**changes: object) -> str:
    data = yaml.safe_load(X8.read_text())
    for dotted, value in changes.items():
        node = data
        *parents, leaf = dotted.split("__")
        for k in parents:
            node = node.setdefault(k, {})
        node[leaf] = value
    return yaml.safe_dump(data, sort_keys=False)


# (id, scenario text or bytes, field, reason): each a scenario file on its own
SCENARIO_CASES: list[tuple[str, Callable[[], str | bytes], str, str]] = [
    ("binary", lambda: BINARY, "(top level)", "not a UTF-8 text file"),
    ("nul_bytes", lambda: _scenario_text() + "\x00\x00", "(top level)", "NUL byte"),
    ("duplicate_key", lambda: _scenario_text().replace("name: t\n", "name: t\nname: u\n"), "name",
     "key given twice"),
    ("duplicate_nested_key", lambda: _scenario_text().replace("  takeoff_altitude_m: 1.5\n",
                                                              "  takeoff_altitude_m: 1.5\n  takeoff_altitude_m: 3\n"),
     "takeoff_altitude_m", "key given twice"),
    ("unknown_key_misspelt_required", lambda: _scenario_text().replace("vehicle:", "vehicel:"), "vehicel",
     "unknown key"),
    ("unknown_nested_key", lambda: _scenario_text().replace("  time_limit_s: 10", "  time_limit_s: 10\n  colour: red"),
     "sim.colour", "unknown key"),
    ("takeoff_altitude_1e308", lambda: _scenario_text().replace("takeoff_altitude_m: 1.5", "takeoff_altitude_m: 1e308"),
     "mission.takeoff_altitude_m", "less than or equal to 1000"),
    ("wind_1e30", lambda: _scenario_text().replace("  time_limit_s: 10", "  time_limit_s: 10\n  wind: {mean_ned_m_s: [1e30, 0, 0]}"),
     "sim.wind.mean_ned_m_s[0]", "within +-50 m/s"),
    ("gust_std", lambda: _scenario_text().replace("  time_limit_s: 10", "  time_limit_s: 10\n  wind: {gust_std_m_s: 1e9}"),
     "sim.wind.gust_std_m_s", "less than or equal to 20"),
    ("waypoint_speed", lambda: _scenario_text().replace("speed_m_s: 0.5}", "speed_m_s: 1e6}", 1),
     "mission.waypoints[0].speed_m_s", "less than or equal to 100"),
    ("waypoint_far_away", lambda: _scenario_text().replace("[2.0, 0.0, -1.5]", "[1e9, 0.0, -1.5]"),
     "mission.waypoints[0].position_m[0]", "within +-10000 m"),
    ("time_limit", lambda: _scenario_text().replace("time_limit_s: 10", "time_limit_s: 1e12"),
     "sim.time_limit_s", "less than or equal to 86400"),
    ("restitution", lambda: _scenario_text().replace("thickness_m: 0.2}", "thickness_m: 0.2, restitution: 3}"),
     "world.walls[0].restitution", "less than or equal to 1"),
    ("waypoint_below_floor", lambda: _scenario_text().replace("[2.0, 1.0, -1.5]", "[2.0, 1.0, 0.5]"),
     "mission.waypoints[1].position_m", "below the floor"),
    ("waypoint_inside_wall", lambda: _scenario_text().replace("[2.0, 1.0, -1.5]", "[5.0, 1.0, -1.5]"),
     "mission.waypoints[1].position_m", "inside wall 'w1'"),
    ("waypoint_inside_pole", lambda: _scenario_text().replace("[2.0, 1.0, -1.5]", "[0.1, 4.0, -1.0]"),
     "mission.waypoints[1].position_m", "inside cylinder 'pole'"),
    ("start_inside_wall", lambda: _scenario_text().replace("start: {position_m: [0.0, 0.0]", "start: {position_m: [5.0, 0.5]"),
     "start.position_m", "overlaps wall 'w1'"),
    ("start_cage_overlaps_wall", lambda: _scenario_text().replace("start: {position_m: [0.0, 0.0]", "start: {position_m: [4.6, 0.0]"),
     "start.position_m", "overlaps wall 'w1'"),
    ("start_under_pole", lambda: _scenario_text().replace("start: {position_m: [0.0, 0.0]", "start: {position_m: [0.0, 3.7]"),
     "start.position_m", "overlaps cylinder 'pole'"),
    ("vehicle_is_a_directory", lambda: _scenario_text(vehicle=ROOT / "config"), "vehicle", "not a file"),
]

# (id, vehicle text or bytes, field, reason): a vehicle file named by a good scenario
VEHICLE_CASES: list[tuple[str, Callable[[], str | bytes], str, str]] = [
    ("binary", lambda: BINARY, "(top level)", "not a UTF-8 text file"),
    ("mass_1e300", lambda: _vehicle_with(mass_kg=1e300), "mass_kg", "less than or equal to 1000"),
    ("autopilot_tilt_720", lambda: _vehicle_with(autopilot__max_tilt_deg=720), "autopilot.max_tilt_deg",
     "must be in (0, 90] deg"),
    ("hold_speed", lambda: _vehicle_with(hold__max_speed_m_s=1e4), "hold.max_speed_m_s", "less than or equal to 100"),
    ("duplicate_key", lambda: X8.read_text() + "\nmass_kg: 9\n", "mass_kg", "key given twice"),
    ("unknown_key", lambda: X8.read_text() + "\nmass_lb: 9\n", "mass_lb", "unknown key"),
]

# (id, companion settings text or bytes, field, reason)
CONFIG_CASES: list[tuple[str, Callable[[], str | bytes], str, str]] = [
    ("binary", lambda: BINARY, "(top level)", "not a UTF-8 text file"),
    ("tracking_tilt_400", lambda: "tracking: {max_tilt_deg: 400}\n", "tracking.max_tilt_deg", "must be in (0, 90) deg"),
    ("stabilize_tilt_90", lambda: "stabilize: {max_tilt_deg: 90}\n", "stabilize.max_tilt_deg", "must be in (0, 90) deg"),
    ("imu_timeout_100", lambda: "watchdog: {imu_timeout_s: 100}\n", "watchdog.imu_timeout_s",
     "less than or equal to 0.5"),
    ("takeoff_timeout", lambda: "takeoff_timeout_s: 1e9\n", "takeoff_timeout_s", "less than or equal to 3600"),
    ("duplicate_key", lambda: "watchdog:\n  imu_timeout_s: 0.1\n  imu_timeout_s: 0.2\n", "imu_timeout_s",
     "key given twice"),
    ("unknown_key", lambda: "watchdog: {imu_timeout: 0.1}\n", "watchdog.imu_timeout", "unknown key"),
]


def _write(path: Path, content: str | bytes) -> Path:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def _assert_one_line(rc: int, err: str, *parts: str) -> None:
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert "Traceback" not in err
    for part in parts:
        assert part in lines[0], (part, lines[0])


def _companion(argv: list[str], capfd: pytest.CaptureFixture) -> tuple[int, str]:
    capfd.readouterr()
    rc = companion_main(argv)
    return rc, capfd.readouterr().err


def _shim(argv: list[str], capfd: pytest.CaptureFixture) -> tuple[int, str]:
    capfd.readouterr()
    rc = shim_main(argv)
    return rc, capfd.readouterr().err


def _suite(tmp: Path, scenario: Path, config: Path | None = None) -> Path:
    cfg = f"companion_config: {config}\n" if config else ""
    return _write(tmp / "suite.yaml", f"name: s\nseeds: [1]\n{cfg}scenarios:\n  - {{path: {scenario}}}\n")


SCENARIO_COMMANDS: dict[str, Callable[[Path, Path], list[str] | None]] = {
    "check": lambda f, tmp: ["check", str(f)],
    "sim": lambda f, tmp: ["sim", str(f), "--out", str(tmp / "out"), "--quiet"],
    "run": lambda f, tmp: ["run", str(f), "--out", str(tmp / "out"), "--listen", "127.0.0.1:0"],
    "sweep": lambda f, tmp: ["sweep", str(_suite(tmp, f)), "--out", str(tmp / "out"), "--no-progress"],
}


@pytest.mark.parametrize("command", [*SCENARIO_COMMANDS, "sitl-shim"])
@pytest.mark.parametrize("case, make, field, reason", SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario(tmp_path: Path, capfd: pytest.CaptureFixture, command: str, case: str, make, field: str,
                      reason: str) -> None:
    bad = _write(tmp_path / "bad_scenario.yaml", make())
    if command == "sitl-shim":
        rc, err = _shim([str(bad), "--bind", "127.0.0.1:0"], capfd)
    else:
        rc, err = _companion(SCENARIO_COMMANDS[command](bad, tmp_path), capfd)
    _assert_one_line(rc, err, str(bad), f": {field}:" if not field.startswith("(") else field, reason)


@pytest.mark.parametrize("command", [*SCENARIO_COMMANDS, "sitl-shim"])
@pytest.mark.parametrize("case, make, field, reason", VEHICLE_CASES, ids=[c[0] for c in VEHICLE_CASES])
def test_bad_vehicle(tmp_path: Path, capfd: pytest.CaptureFixture, command: str, case: str, make, field: str,
                     reason: str) -> None:
    veh = _write(tmp_path / "bad_vehicle.yaml", make())
    scen = _write(tmp_path / "scenario.yaml", _scenario_text(vehicle=veh))
    if command == "sitl-shim":
        rc, err = _shim([str(scen), "--bind", "127.0.0.1:0"], capfd)
    else:
        rc, err = _companion(SCENARIO_COMMANDS[command](scen, tmp_path), capfd)
    _assert_one_line(rc, err, str(veh), field, reason)


CONFIG_COMMANDS: dict[str, Callable[[Path, Path, Path], list[str]]] = {
    "check": lambda c, s, tmp: ["check", str(c)],
    "sim": lambda c, s, tmp: ["sim", str(s), "--config", str(c), "--out", str(tmp / "out"), "--quiet"],
    "run": lambda c, s, tmp: ["run", str(s), "--config", str(c), "--out", str(tmp / "out"), "--listen", "127.0.0.1:0"],
    "sweep": lambda c, s, tmp: ["sweep", str(_suite(tmp, s, c)), "--out", str(tmp / "out"), "--no-progress"],
}


@pytest.mark.parametrize("command", CONFIG_COMMANDS)
@pytest.mark.parametrize("case, make, field, reason", CONFIG_CASES, ids=[c[0] for c in CONFIG_CASES])
def test_bad_companion_config(tmp_path: Path, capfd: pytest.CaptureFixture, command: str, case: str, make,
                              field: str, reason: str) -> None:
    cfg = _write(tmp_path / "bad_companion.yaml", make())
    scen = _write(tmp_path / "scenario.yaml", _scenario_text())
    rc, err = _companion(CONFIG_COMMANDS[command](cfg, scen, tmp_path), capfd)
    _assert_one_line(rc, err, str(cfg), field, reason)


@pytest.mark.parametrize("case, content, field, reason", [
    ("binary", BINARY, "(top level)", "not a UTF-8 text file"),
    ("duplicate_key", "name: s\nseeds: [1]\nseeds: [2]\nscenarios:\n  - {path: x.yaml}\n", "seeds", "key given twice"),
    ("unknown_key", "name: s\nseed: [1]\nscenarios:\n  - {path: x.yaml}\n", "seed", "unknown key (did you mean 'seeds'?)"),
])
def test_bad_suite(tmp_path: Path, capfd: pytest.CaptureFixture, case: str, content: str | bytes, field: str,
                   reason: str) -> None:
    suite = _write(tmp_path / "bad_suite.yaml", content)
    rc, err = _companion(["sweep", str(suite), "--out", str(tmp_path / "out"), "--no-progress"], capfd)
    _assert_one_line(rc, err, str(suite), field, reason)


@pytest.mark.parametrize("name, content, reason", [
    ("summary.json", BINARY, "not a UTF-8 text file"),
    ("summary.json", "{\"rows\": [", "invalid JSON"),
])
def test_bad_plot_inputs(tmp_path: Path, capfd: pytest.CaptureFixture, name: str, content: str | bytes,
                         reason: str) -> None:
    bad = _write(tmp_path / name, content)
    rc, err = _companion(["plot", str(tmp_path)], capfd)
    _assert_one_line(rc, err, str(bad), reason)


def test_plot_of_a_missing_directory(tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    rc, err = _companion(["plot", str(tmp_path / "nope")], capfd)
    _assert_one_line(rc, err, str(tmp_path / "nope"), "not found")


@pytest.fixture
def taken_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s.getsockname()[1]
    s.close()


def test_port_in_use_companion_run(tmp_path: Path, capfd: pytest.CaptureFixture, taken_port: int) -> None:
    scen = _write(tmp_path / "scenario.yaml", _scenario_text())
    rc, err = _companion(["run", str(scen), "--listen", f"127.0.0.1:{taken_port}", "--out", str(tmp_path / "o"),
                          "--time-limit", "1"], capfd)
    _assert_one_line(rc, err, f"--listen 127.0.0.1:{taken_port}", "Address already in use")


def test_port_in_use_shim(tmp_path: Path, capfd: pytest.CaptureFixture, taken_port: int) -> None:
    scen = _write(tmp_path / "scenario.yaml", _scenario_text())
    rc, err = _shim([str(scen), "--bind", f"127.0.0.1:{taken_port}"], capfd)
    _assert_one_line(rc, err, f"--bind 127.0.0.1:{taken_port}", "Address already in use")


def test_companion_sim_cannot_bind(tmp_path: Path, capfd: pytest.CaptureFixture, monkeypatch) -> None:
    """``companion sim`` binds 127.0.0.1:0 itself (no port to choose): a failing bind is one line too."""
    import errno

    scen = _write(tmp_path / "scenario.yaml", _scenario_text())

    class NoBind(socket.socket):
        def bind(self, addr):  # type: ignore[override]
            raise OSError(errno.EADDRINUSE, "Address already in use")

    monkeypatch.setattr("companion.evaluation.sim.socket.socket", NoBind)
    rc, err = _companion(["sim", str(scen), "--out", str(tmp_path / "o"), "--quiet"], capfd)
    _assert_one_line(rc, err, "127.0.0.1", "Address already in use")


@pytest.mark.parametrize("command", ["run", "sim", "sweep"])
def test_unwritable_output_directory(tmp_path: Path, capfd: pytest.CaptureFixture, command: str) -> None:
    scen = _write(tmp_path / "scenario.yaml", _scenario_text())
    blocker = _write(tmp_path / "afile", "x")
    argv = {"run": ["run", str(scen), "--listen", "127.0.0.1:0"], "sim": ["sim", str(scen), "--quiet"],
            "sweep": ["sweep", str(_suite(tmp_path, scen)), "--no-progress"]}[command]
    rc, err = _companion([*argv, "--out", str(blocker / "sub")], capfd)
    _assert_one_line(rc, err, str(blocker / "sub"))


@pytest.mark.parametrize("argv", [
    ["-m", "companion.cli", "check", "{bad}"],
    ["-m", "companion.cli", "sim", "{bad}", "--out", "{tmp}/o"],
    ["-m", "sitl_shim", "{bad}"],
], ids=["companion check", "companion sim", "sitl-shim"])
def test_through_the_real_entry_points(tmp_path: Path, argv: list[str]) -> None:
    bad = _write(tmp_path / "bad.yaml", BINARY)
    cmd = [sys.executable, *(a.format(bad=bad, tmp=tmp_path) for a in argv)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=ROOT)
    _assert_one_line(proc.returncode, proc.stderr, str(bad), "(top level)", "not a UTF-8 text file")


def test_shim_port_in_use_through_the_entry_point(tmp_path: Path, taken_port: int) -> None:
    """One line: the taken port is found before pybullet prints its banner."""
    scen = _write(tmp_path / "scenario.yaml", _scenario_text())
    proc = subprocess.run([sys.executable, "-m", "sitl_shim", str(scen), "--bind", f"127.0.0.1:{taken_port}"],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    _assert_one_line(proc.returncode, proc.stderr, f"--bind 127.0.0.1:{taken_port}", "Address already in use")


def test_good_files_still_pass(tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    """The reference scenario above is valid (each case breaks one thing), and so is touching a wall
    at the start or aiming a hold-policy impact through it."""
    scen = _write(tmp_path / "scenario.yaml", _scenario_text())
    touching = _write(tmp_path / "touching.yaml", _scenario_text().replace(
        "start: {position_m: [0.0, 0.0]", "start: {position_m: [4.5, 0.0]"))  # cage face at 4.9: touching
    aim = _write(tmp_path / "aim.yaml", _scenario_text().replace("contact_policy: slide", "contact_policy: hold")
                 .replace("[2.0, 1.0, -1.5]", "[5.0, 1.0, -1.5]"))
    rc, _ = _companion(["check", str(scen), str(touching), str(aim)], capfd)
    assert rc == 0
