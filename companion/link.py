"""UDP link to the flight controller: moves bytes, nothing else.

Binds a local address (default 0.0.0.0:14540, where PX4's onboard/offboard link
sends) and sends to the FC's address: given (``remote``), or learned. With ``confirm_peer=False``
(the default) that is the first datagram's sender; with ``confirm_peer=True`` (the app) only an
address the caller vouches for with :meth:`UdpLink.confirm_peer` (a datagram that carried accepted FC
frames), and once the peer is known datagrams from any other address are dropped and counted
(``rx_foreign_addr``): the stream never moves to a stranger. Decoding is
the codec's job. Optionally writes a ``.tlog`` (for each packet an 8-byte big-endian
microsecond Unix timestamp followed by the raw bytes, both directions), flushed at
least every second and on close.
"""

from __future__ import annotations

import asyncio
import socket
import struct
import time
from pathlib import Path
from typing import Any

from .codec import split_packets


class TlogWriter:
    def __init__(self, path: str | Path, flush_every_s: float = 1.0):
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self._flush_every = flush_every_s
        self._last_flush = time.monotonic()

    def write(self, data: bytes) -> None:
        """Record a datagram: one tlog record per MAVLink packet in it."""
        if self._f.closed:
            return
        stamp = struct.pack(">Q", int(time.time() * 1e6))
        for packet in split_packets(data):
            self._f.write(stamp + packet)
        now = time.monotonic()
        if now - self._last_flush >= self._flush_every:
            self._f.flush()
            self._last_flush = now

    def flush(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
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
