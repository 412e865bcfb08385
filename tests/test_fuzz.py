"""Fuzzed link while the companion and the shim fly (tests/fuzz_link.py): random, truncated, bit-flipped
and random-valid frames of every message id of the common dialect.

* from a stranger, at both the companion's and the shim's ports, unsigned: every frame is dropped by
  the source checks (counted), and the mission completes;
* in the path itself (the very address each side expects), with MAVLink 2 signing on both sides: the
  forwarded datagrams are corrupted now and then and the frames are inserted into both streams; the
  signature is the only defence there, and the mission completes.

Either way: no traceback in either process, every setpoint the companion sent finite, with thrust in
[0, 1] and tilt within its own limit, and ``companion run`` exits 0 (mission complete, landed). The
benchmark with 10^5 frames: ``python tests/fuzz_link.py --frames 100000 [--mode inpath --signing]``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from fuzz_link import fly_fuzzed

pytestmark = pytest.mark.slow
FRAMES = 10_000


@pytest.mark.parametrize("mode, signing", [("stranger", False), ("inpath", True)])
def test_fuzzed_link_while_flying(tmp_path: Path, mode: str, signing: bool) -> None:
    key = None
    if signing:
        key = tmp_path / "key.bin"
        key.write_bytes(os.urandom(32))
    r = fly_fuzzed(tmp_path / "run", FRAMES, mode, seed=7, signing_key=key)
    where = f"logs in {r.out}"
    print(f"{mode}: {r.frames_sent} frames {r.by_kind}, {r.setpoints} setpoints, {r.wall_s:.0f} s")
    assert r.frames_sent >= FRAMES, (r.frames_sent, where)
    assert not r.tracebacks, r.tracebacks
    assert not r.unsafe_setpoints, (r.unsafe_setpoints[:5], where)
    assert r.setpoints > 1000, where
    assert r.companion_exit == 0, f"companion run exit {r.companion_exit}; {where}"
    result = json.loads((r.out / "result.json").read_text())
    assert result["mission_completed"] and result["final_phase"] == "LANDED", (result, where)
    stats = result["link_stats"]
    shim_exit = next(json.loads(x) for x in (r.out / "shim_events.jsonl").read_text().splitlines()
                     if '"shim_exit"' in x)
    shim_stats = shim_exit["link_stats"]
    if mode == "stranger":  # dropped at the door (another address) and counted, on both sides
        # every datagram the stranger sent (loopback may drop a few when a socket buffer is full)
        assert sum(stats["foreign_addresses"].values()) >= 0.9 * r.datagrams_to["companion"], (stats, r.datagrams_to)
        assert shim_stats["foreign_address_datagrams"] >= 0.9 * r.datagrams_to["shim"], (shim_stats, r.datagrams_to)
    else:  # in the path: only the signature tells
        assert sum(stats["signature_rejected"].values()) > 0, stats
        assert sum(shim_stats["signature_rejected"].values()) > 0, shim_stats
