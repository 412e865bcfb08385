"""UDP link to the flight controller: moves bytes, nothing else.

Binds a local address (default 0.0.0.0:14540, where PX4's onboard/offboard link
sends) and sends to the FC's address: given (``remote``), or learned. With ``confirm_peer=False``
(the default) that is the first datagram's sender; with ``confirm_peer=True`` (the app) only an
address the caller vouches for with :meth:`UdpLink.confirm_peer` (a datagram that carried accepted FC
frames), and once the peer is known datagrams from any other address are dropped and counted
(``rx_foreign_addr``): the stream never moves to a stranger. Decoding is
the codec's job. Optionally writes a ``.tlog`` (for each packet an 8-byte big-endian
microsecond Unix timestamp followed by one whole, CRC-valid MAVLink frame, both directions;
malformed bytes are dropped and counted), written at most 50 ms after the frame and on close.
"""

from __future__ import annotations

import asyncio
import socket
import struct
import time
from pathlib import Path
from typing import Any

from companion.io.flush_timer import FlushTimer

try:
    from fastcrc.crc16 import mcrf4xx as _crc16  # what pymavlink itself uses when present
except Exception:  # pragma: no cover - fastcrc is a pymavlink dependency
    def _crc16(data: Any, initial: int) -> int:
        from pymavlink.generator.mavcrc import x25crc

        c = x25crc()
        c.crc = initial
        c.accumulate(bytes(data))
        return c.crc


TLOG_FLUSH_S = 0.05  # buffered records reach the file at most this long (wall) after they were written


def _frame_specs() -> dict[int, tuple[bytes, int]]:
    """msg id -> (CRC extra byte, full payload length incl. extensions) of every message the codec knows."""
    from companion.io.codec import mavlink  # the common dialect with ESC_INFO / ESC_STATUS registered

    return {mid: (bytes((cls.crc_extra,)), cls.unpacker.size) for mid, cls in mavlink.mavlink_map.items()}


def whole_frames(data: bytes, specs: dict[int, tuple[bytes, int]]) -> tuple[list[bytes], int]:
    """The whole, CRC-valid MAVLink frames in ``data`` (v2, signature kept, and v1) and the number of
    bytes that are not part of one (garbage, truncated or corrupted frames, unknown message ids,
    unknown incompatibility flags): scanning resumes at the next start byte after a bad one, as
    pymavlink's own parser resyncs."""
    out: list[bytes] = []
    dropped = 0
    i, n = 0, len(data)
    crc16, get = _crc16, specs.get
    while i < n:
        size = 0
        if data[i] == 0xFD:
            if i + 12 <= n and not data[i + 2] & 0xFE:
                plen = data[i + 1]
                end = i + 10 + plen  # the CRC's first byte
                spec = get(data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16))
                if (spec is not None and plen <= spec[1] and end + 2 <= n
                        and crc16(data[i + 1:end] + spec[0], 0xFFFF) == data[end] | (data[end + 1] << 8)):
                    size = 12 + plen + (13 if data[i + 2] & 0x01 else 0)
                    if i + size > n:
                        size = 0  # signature cut off
        elif data[i] == 0xFE and i + 8 <= n:
            plen = data[i + 1]
            end = i + 6 + plen
            spec = get(data[i + 5])
            if (spec is not None and plen <= spec[1] and end + 2 <= n
                    and crc16(data[i + 1:end] + spec[0], 0xFFFF) == data[end] | (data[end + 1] << 8)):
                size = 8 + plen
        if size:
            out.append(data[i:i + size])
            i += size
            continue
        # not a frame here: skip to the next possible start byte
        a, b = data.find(b"\xfd", i + 1), data.find(b"\xfe", i + 1)
        j = min(a, b) if a >= 0 and b >= 0 else max(a, b)
        if j < 0:
            j = n
        dropped += j - i
        i = j
    return out, dropped


class TlogWriter:
    """``mavlink.tlog``: for each MAVLink frame an 8-byte big-endian microsecond Unix timestamp and
    the frame. Only whole, CRC-valid frames of known messages are kept (a malformed datagram would
    otherwise desynchronise every reader of the file); the rest is counted in ``dropped_bytes``.
    Records are buffered and written whole, at most ``flush_every_s`` of wall time after the first
    unwritten one (a timer on the running event loop; without one, judged on every write), so a hard kill loses at
    most that much and the file always ends on a record boundary."""

    def __init__(self, path: str | Path, flush_every_s: float = TLOG_FLUSH_S):
        self.path = Path(path)
        self._f = open(self.path, "wb", buffering=0)
        self._buf = bytearray()
        self._flush_timer = FlushTimer(self.flush, flush_every_s)
        self._specs = _frame_specs()
        self.frames = 0
        self.dropped_bytes = 0

    def write(self, data: bytes) -> None:
        """Record a datagram: one tlog record per whole, valid MAVLink frame in it."""
        if self._f.closed:
            return
        frames, dropped = whole_frames(data, self._specs)
        if dropped:
            self.dropped_bytes += dropped
        if not frames:
            return
        stamp = struct.pack(">Q", int(time.time() * 1e6))
        buf = self._buf
        for frame in frames:
            buf += stamp
            buf += frame
        self.frames += len(frames)
        self._flush_timer.wrote()

    def flush(self) -> None:
        if self._f.closed or not self._buf:
            return
        data, self._buf = self._buf, bytearray()
        view = memoryview(data)
        while view:  # whole records per write; a short write is continued
            view = view[self._f.write(view):]
        self._flush_timer.flushed()

    def close(self) -> None:
        self._flush_timer.cancel()
        if not self._f.closed:
            try:
                self.flush()
            finally:
                self._f.close()


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, link: "UdpLink"):
        self.link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.link._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # e.g. ICMP port unreachable
        self.link.errors += 1


class UdpLink:
    """``await UdpLink.open(bind)``; ``await recv()`` gives datagrams; ``send(b)``."""

    def __init__(self, tlog_path: str | Path | None = None, remote: tuple[str, int] | None = None,
                 confirm_peer: bool = False):
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] | None = remote
        self._confirm_peer = confirm_peer
        self.rx_foreign_addr: dict[str, int] = {}  # "host:port" -> datagrams dropped (not the FC's address)
        self.last_sender: tuple[str, int] | None = None  # sender of the datagram recv() returned last
        self.local_port: int | None = None
        self.tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        self._queue: asyncio.Queue[tuple[bytes, tuple[str, int]]] = asyncio.Queue()
        self.errors = 0
        self.rx_packets = 0
        self.tx_packets = 0
        self.tx_dropped = 0  # sends before the FC's address is known

    async def open(self, bind: tuple[str, int] | socket.socket = ("0.0.0.0", 14540)) -> "UdpLink":
        """Bind ``(host, port)``, or adopt an already bound UDP socket (datagrams that reached it
        before are not lost)."""
        loop = asyncio.get_running_loop()
        if isinstance(bind, socket.socket):
            transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=bind)
        else:
            transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), local_addr=bind)
        self.transport = transport  # type: ignore[assignment]
        self.local_port = transport.get_extra_info("sockname")[1]
        return self

    def _on_datagram(self, data: bytes, addr: Any) -> None:
        if self.peer is None:
            if not self._confirm_peer:
                self.peer = (addr[0], addr[1])
        elif self._confirm_peer and (addr[0], addr[1]) != self.peer:
            key = f"{addr[0]}:{addr[1]}"
            self.rx_foreign_addr[key] = self.rx_foreign_addr.get(key, 0) + 1
            return
        self.rx_packets += 1
        if self.tlog is not None:
            self.tlog.write(data)
        self._queue.put_nowait((data, (addr[0], addr[1])))

    def confirm_peer(self, addr: tuple[str, int] | None) -> None:
        """Send to ``addr`` from now on, if no peer is known yet (it never moves once set)."""
        if self.peer is None and addr is not None:
            self.peer = addr

    def pending(self) -> bool:
        """True when received datagrams are waiting to be read."""
        return not self._queue.empty()

    async def recv(self) -> bytes:
        data, self.last_sender = await self._queue.get()
        return data

    def recv_nowait(self) -> bytes | None:
        try:
            data, self.last_sender = self._queue.get_nowait()
        except asyncio.QueueEmpty:
            return None
        return data

    def send(self, data: bytes) -> bool:
        if self.transport is None or self.peer is None or self.transport.is_closing():
            self.tx_dropped += 1
            return False
        self.transport.sendto(data, self.peer)
        self.tx_packets += 1
        if self.tlog is not None:
            self.tlog.write(data)
        return True

    def close(self) -> None:
        try:
            if self.transport is not None:
                self.transport.close()
        finally:
            if self.tlog is not None:
                self.tlog.close()
