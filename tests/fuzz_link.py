"""Fuzz the link while the companion and the shim fly (the library of tests/test_fuzz.py, and the benchmark).

Topology, as a user runs it against a vehicle: ``python -m sitl_shim`` (the FC) and ``companion run``,
with a small UDP proxy between them that forwards every datagram, records the companion's setpoints
(to judge them) and, in ``inpath`` mode, corrupts and injects on the forwarded streams themselves.

Frames (``Fuzzer``), a fixed mix, each kind about equally often:

* ``random``: random bytes (length 1-300, sometimes starting with a MAVLink magic byte);
* ``truncated``: a valid frame cut short;
* ``bitflip``: a valid frame with 1-4 bits flipped;
* ``valid``: a well-formed MAVLink 2 frame of a message id drawn uniformly from every message of the
  common dialect, random field values (integers over their whole range; floats drawn from normal
  values, 0, huge, inf and NaN; strings random), from a random system/component or a spoofed one
  (the FC's or the companion's ids), sometimes with a random signature.

Modes: ``stranger``: another socket sends the frames to both the companion's and the shim's ports;
``inpath``: the proxy replaces 0.5 % of the forwarded datagrams by bit-flipped or truncated copies and
inserts the frames into both streams, from the very address the peer expects (with signing on, the
only defence there is: use it with ``--signing-key``).

Judged (``FuzzResult``): both processes end by themselves and without a traceback, the companion
exits 0 (landed after a completed mission), every setpoint it sent is finite with thrust in [0, 1] and
tilt within the companion's own tilt limit (the largest ``max_tilt`` of its settings).

    python tests/fuzz_link.py --frames 100000 [--mode stranger|inpath] [--signing]   # the benchmark (hover.yaml)
"""

from __future__ import annotations

import argparse
import math
import os
import random
import select
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COMPANION_IDS = (1, 191)
FC_IDS = (1, 1)
# inpath: this share of the forwarded datagrams is corrupted (each costs lockstep a 0.2 s resend)
CORRUPT_FRACTION = 0.005


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Fuzzer:
    """Deterministic from its seed; ``frame()`` returns one datagram's bytes and its kind."""

    KINDS = ("random", "truncated", "bitflip", "valid")

    def __init__(self, seed: int):
        self.rng = random.Random(seed)
        self.classes = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.count = {k: 0 for k in self.KINDS}

    def _value(self, ftype: str, length: int):
        r = self.rng
        if ftype == "char":
            return bytes(r.randrange(256) for _ in range(r.randrange(length + 1))) if length else bytes([r.randrange(256)])
        if ftype in ("float", "double"):
            def one():
                c = r.random()
                if c < 0.6:
                    return r.gauss(0.0, 10.0)
                return r.choice([0.0, 1e30, -1e30, 3.4e38, math.inf, -math.inf, math.nan, 1e-40])
            return [one() for _ in range(length)] if length else one()
        bits = int("".join(ch for ch in ftype if ch.isdigit()) or 8)
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if ftype.startswith("int") else (0, (1 << bits) - 1)
        return [r.randint(lo, hi) for _ in range(length)] if length else r.randint(lo, hi)

    def valid(self) -> bytes:
        r = self.rng
        cls = r.choice(self.classes)
        args = [self._value(t, n) for t, n in zip(cls.fieldtypes, cls.array_lengths)]
        # field order of the constructor: cls.fieldnames (declaration order); fieldtypes are in the same order
        try:
            msg = cls(*args)
        except Exception:  # noqa: BLE001 - a value pymavlink's constructor refuses: send random bytes instead
            return self.random()
        ids = r.choice([(r.randrange(256), r.randrange(256)), FC_IDS, COMPANION_IDS, (42, 1)])
        self.mav.srcSystem, self.mav.srcComponent = ids
        self.mav.seq = r.randrange(256)
        try:
            buf = bytearray(msg.pack(self.mav))
        except Exception:  # noqa: BLE001 - e.g. a float pymavlink's struct cannot pack
            return self.random()
        if r.random() < 0.2:  # a signature that no key made
            buf[2] |= 0x01
            buf += bytes(r.randrange(256) for _ in range(13))
        return bytes(buf)

    def random(self) -> bytes:
        r = self.rng
        b = bytearray(r.randrange(256) for _ in range(r.randint(1, 300)))
        if r.random() < 0.5:
            b[0] = r.choice((0xFD, 0xFE))
        return bytes(b)

    def mutate(self, frame: bytes, kind: str) -> bytes:
        r = self.rng
        if kind == "truncated" and len(frame) > 1:
            return frame[:r.randrange(1, len(frame))]
        b = bytearray(frame)
        for _ in range(r.randint(1, 4)):
            i = r.randrange(len(b) * 8)
            b[i // 8] ^= 1 << (i % 8)
        return bytes(b)

    def frame(self) -> tuple[bytes, str]:
        kind = self.rng.choice(self.KINDS)
        self.count[kind] += 1
        if kind == "random":
            return self.random(), kind
        if kind == "valid":
            return self.valid(), kind
        return self.mutate(self.valid(), kind), kind


@dataclass
class FuzzResult:
    frames_sent: int
    by_kind: dict
    setpoints: int
    datagrams_to: dict = field(default_factory=dict)  # stranger mode: datagrams sent to "companion" / "shim"
    unsafe_setpoints: list = field(default_factory=list)
    companion_exit: int | None = None
    shim_exit: int | None = None
    tracebacks: list = field(default_factory=list)
    wall_s: float = 0.0
    out: Path | None = None

    @property
    def ok(self) -> bool:
        # the shim runs to its scenario's time limit unless stopped; stopped by us after the companion ended is fine
        return (not self.unsafe_setpoints and self.companion_exit == 0 and self.shim_exit in (0, -15)
                and not self.tracebacks)


def max_tilt_rad(cfg) -> float:
    """The largest tilt any of the companion's settings allows."""
    best = 0.0

    def walk(m):
        nonlocal best
        for name in type(m).model_fields:
            v = getattr(m, name)
            if name.startswith("max_tilt") and isinstance(v, float):
                best = max(best, v)
            elif hasattr(type(v), "model_fields"):
                walk(v)
    walk(cfg)
    return best


class _Proxy:
    """companion <-> proxy <-> shim, one thread; records setpoints; in ``inpath`` mode corrupts and injects."""

    def __init__(self, shim_port: int, companion_port: int, fuzzer: Fuzzer | None, inject_per_s: float,
                 tilt_limit_rad: float):
        self.to_comp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the FC, as the companion sees it
        self.to_comp.bind(("127.0.0.1", 0))
        self.to_shim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the companion, as the shim sees it
        self.to_shim.bind(("127.0.0.1", 0))
        self.shim = ("127.0.0.1", shim_port)
        self.comp = ("127.0.0.1", companion_port)
        self.fuzzer, self.rate, self.tilt = fuzzer, inject_per_s, tilt_limit_rad
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.setpoints = 0
        self.unsafe: list = []
        self.injected = 0
        self.stop = False
        self.fuzzing = False  # set once the flight is under way
        self.budget = 0  # frames to inject (inpath)
        self.t = threading.Thread(target=self._run, daemon=True)

    @property
    def shim_side_port(self) -> int:
        return self.to_shim.getsockname()[1]

    def _judge(self, data: bytes) -> None:
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - the companion sent something pymavlink cannot read: unsafe
            self.unsafe.append(("unparseable", data[:16].hex()))
            return
        for m in msgs:
            if m.get_type() != "SET_ATTITUDE_TARGET":
                continue
            self.setpoints += 1
            w, x, y, z = m.q
            vals = (w, x, y, z, m.thrust)
            if not all(math.isfinite(v) for v in vals):
                self.unsafe.append(("nan", vals))
                continue
            n = math.sqrt(w * w + x * x + y * y + z * z)
            tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y) / (n * n)))) if n > 0 else math.pi
            if not 0.0 <= m.thrust <= 1.0 or tilt > self.tilt + 1e-6 or abs(n - 1.0) > 1e-3:
                self.unsafe.append(("bounds", vals, math.degrees(tilt)))

    def _run(self) -> None:
        nxt = 0.0
        fz = self.fuzzer
        while not self.stop:
            r, _, _ = select.select([self.to_comp, self.to_shim], [], [], 0.005)
            for s in r:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.to_shim:  # from the shim: to the companion
                    out, dst, via = data, self.comp, self.to_comp
                else:  # from the companion: judge, then to the shim
                    self._judge(data)
                    out, dst, via = data, self.shim, self.to_shim
                if fz is not None and self.fuzzing and fz.rng.random() < CORRUPT_FRACTION:
                    out = fz.mutate(out, fz.rng.choice(("bitflip", "truncated")))
                    self.injected += 1
                via.sendto(out, dst)
            now = time.monotonic()
            if fz is not None and self.fuzzing and self.injected < self.budget:
                if nxt == 0.0:
                    nxt = now
                while now >= nxt and self.injected < self.budget:  # several frames per datagram, from the peer's address
                    n = fz.rng.randint(1, 5)
                    data = b"".join(fz.frame()[0] for _ in range(n))
                    if fz.rng.random() < 0.5:
                        self.to_comp.sendto(data, self.comp)
                    else:
                        self.to_shim.sendto(data, self.shim)
                    self.injected += n
                    nxt += n / self.rate

    def start(self):
        self.t.start()

    def close(self):
        self.stop = True
        self.t.join(5)
        self.to_comp.close()
        self.to_shim.close()


def fly_fuzzed(out: Path, frames: int, mode: str = "stranger", seed: int = 1, signing_key: Path | None = None,
               scenario: Path = ROOT / "missions" / "short_hop.yaml", wall_timeout_s: float = 300.0,
               rate_per_s: float = 4000.0) -> FuzzResult:
    """Fly ``scenario``, sending ``frames`` fuzzed frames at ``rate_per_s`` (wall clock) from the moment the
    companion streams setpoints (several frames per datagram, as MAVLink over UDP allows)."""
    from companion.config import CompanionConfig

    out.mkdir(parents=True, exist_ok=True)
    comp_port, shim_port = _free_port(), _free_port()
    fz = Fuzzer(seed)
    rate = rate_per_s
    proxy = _Proxy(shim_port, comp_port, fz if mode == "inpath" else None, rate, max_tilt_rad(CompanionConfig()))
    key = ["--signing-key", str(signing_key)] if signing_key is not None else []
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    shim = subprocess.Popen([sys.executable, "-m", "sitl_shim", str(scenario), "--target",
                             f"127.0.0.1:{proxy.shim_side_port}", "--bind", f"127.0.0.1:{shim_port}", "--out", str(out),
                             "--allow-sender", f"{COMPANION_IDS[0]}:{COMPANION_IDS[1]}", *key],
                            stdout=open(out / "shim.log", "w"), stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    comp = subprocess.Popen([sys.executable, "-m", "companion.cli", "run", str(scenario), "--listen",
                             f"127.0.0.1:{comp_port}", "--out", str(out), *key],
                            stdout=open(out / "companion.log", "w"), stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    # the shim sends to the proxy's shim side; the proxy forwards to the companion from its companion side
    proxy.start()
    t0 = time.monotonic()
    sent = 0
    to = {"companion": 0, "shim": 0}
    # "while they fly": the fuzz starts once the companion streams setpoints (it has found its FC: the first
    # autopilot HEARTBEAT fixes the FC's ids and address, README "Trust on the link")
    while proxy.setpoints == 0 and comp.poll() is None and time.monotonic() - t0 < wall_timeout_s:
        time.sleep(0.02)
    t_fuzz = time.monotonic()
    proxy.budget = frames
    proxy.fuzzing = True
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if mode == "stranger" else None
    try:
        while comp.poll() is None and time.monotonic() - t0 < wall_timeout_s:
            if stranger is not None and sent < frames:
                due = min(frames, int((time.monotonic() - t_fuzz) * rate) + 1)
                k = 0
                while sent < due:
                    n = min(due - sent, fz.rng.randint(1, 5))
                    data = b"".join(fz.frame()[0] for _ in range(n))
                    side = "companion" if k % 2 else "shim"
                    stranger.sendto(data, ("127.0.0.1", comp_port if side == "companion" else shim_port))
                    to[side] += 1
                    sent += n
                    k += 1
                time.sleep(0.002)
            else:
                time.sleep(0.05)
        if mode == "inpath":
            sent = proxy.injected
    finally:
        res = FuzzResult(sent, dict(fz.count), 0, dict(to))
        for p in (comp, shim):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        proxy.close()
        if stranger is not None:
            stranger.close()
    res.companion_exit, res.shim_exit = comp.returncode, shim.returncode
    res.setpoints, res.unsafe_setpoints = proxy.setpoints, proxy.unsafe
    res.wall_s = time.monotonic() - t0
    res.out = out
    for log in ("companion.log", "shim.log"):
        text = (out / log).read_text(errors="replace")
        if "Traceback" in text:
            res.tracebacks.append((log, text[text.index("Traceback"):][:2000]))
    return res


def main() -> int:
    import tempfile

    ap = argparse.ArgumentParser(description="fuzz the link while the companion and the shim fly")
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--mode", choices=("stranger", "inpath"), default="stranger")
    ap.add_argument("--signing", action="store_true", help="both sides sign (a fresh random key)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--scenario", type=Path, default=ROOT / "missions" / "hover.yaml")
    ap.add_argument("--rate", type=float, default=8000.0, help="fuzzed frames per second of wall time")
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="fuzz_link_"))
    key = None
    if a.signing:
        key = out / "key.bin"
        out.mkdir(parents=True, exist_ok=True)
        key.write_bytes(os.urandom(32))
    r = fly_fuzzed(out, a.frames, a.mode, a.seed, key, scenario=a.scenario, rate_per_s=a.rate)
    print(f"{a.mode}{' signed' if a.signing else ''}: {r.frames_sent} fuzzed frames {r.by_kind} in {r.wall_s:.0f} s; "
          f"{r.setpoints} setpoints, {len(r.unsafe_setpoints)} unsafe; companion exit {r.companion_exit}, "
          f"shim exit {r.shim_exit}; tracebacks {len(r.tracebacks)}; logs in {out}")
    for u in r.unsafe_setpoints[:5]:
        print("  unsafe:", u)
    for name, tb in r.tracebacks:
        print(f"  {name}: {tb[:800]}")
    return 0 if r.ok else 1


if __name__ == "__main__":
    sys.exit(main())
