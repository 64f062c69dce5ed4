"""Live MAVLink sources: transports that move bytes, and a sans-IO codec that turns them into messages.

Transports (all push received chunks into one bounded ``asyncio.Queue[bytes]``; a full queue drops
the chunk and counts it):

- ``udpin:HOST:PORT``  bind and listen; replies go to the last sender (the vehicle or a router);
- ``udpout:HOST:PORT`` send to HOST:PORT from an ephemeral port (the far end answers there);
- ``tcp:HOST:PORT``    connect, reconnecting every second after a drop;
- ``tcpin:HOST:PORT``  listen, serve the latest client;
- a serial device ``/dev/ttyACM0[,BAUD]`` (or ``serial:/dev/ttyACM0:BAUD``): pymavlink's
  ``mavutil`` in one reader thread, feeding the same queue; writes go through that thread.

UDP and TCP use asyncio protocols (nothing blocks the loop); decoding is ``MavCodec.feed``, which
calls pymavlink's ``MAVLink.parse_buffer`` on whatever bytes arrived.

A UDP socket asks the kernel for a receive buffer of ``UDP_RCVBUF_BYTES`` (the kernel caps it at
``net.core.rmem_max``); datagrams the kernel still drops for a full buffer (the daemon starved of
CPU) never reach the queue, so ``kernel_dropped()`` reads the socket's drop counter from
``/proc/net/udp`` (Linux; 0 elsewhere and for TCP and serial links).
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import hashlib
import hmac
import logging
import os
import queue
import socket
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeAlias

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from monitor.daemon.config import DEFAULT_BAUD, MAV_COMP_ID_ONBOARD_COMPUTER
from monitor.errors import ConfigError, LinkError

log = logging.getLogger(__name__)

MAVLinkMessage: TypeAlias = Any  # pymavlink message classes carry no type hints
SIGNING_EPOCH_S = 1420070400  # MAVLink 2 signing timestamps count 10 us from 2015-01-01
UDP_RCVBUF_BYTES = 4 << 20


@dataclass(frozen=True)
class Endpoint:
    kind: str  # "udpin", "udpout", "tcp", "tcpin", "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD


def parse_url(url: str, default_baud: int = DEFAULT_BAUD) -> Endpoint:
    """A pymavlink-style connection string; ``LinkError`` names what is wrong."""
    for kind in ("udpin", "udpout", "tcpin", "tcp", "udp"):
        if url.startswith(kind + ":"):
            rest = url[len(kind) + 1 :]
            host, sep, port_s = rest.rpartition(":")
            lowest = 0 if kind in ("udpin", "tcpin", "udp") else 1  # 0: any free port
            if not sep or not port_s.isdigit() or not lowest <= int(port_s) < 65536:
                raise LinkError(f"bad connection {url!r}: expected {kind}:HOST:PORT")
            kind = "udpin" if kind == "udp" else kind
            return Endpoint(
                kind, host or ("0.0.0.0" if kind in ("udpin", "tcpin") else ""), int(port_s)
            )
    if url.startswith("serial:"):
        dev, _, baud_s = url[len("serial:") :].rpartition(":")
        if not dev:
            dev, baud_s = baud_s, str(default_baud)
        return Endpoint("serial", device=dev, baud=_baud(baud_s, url))
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        dev, _, baud_s = url.partition(",")
        return Endpoint("serial", device=dev, baud=_baud(baud_s, url) if baud_s else default_baud)
    raise LinkError(
        f"unsupported connection {url!r} (udpin:, udpout:, tcp:, tcpin:, /dev/tty...[,BAUD], "
        "or a .bin/.tlog file)"
    )


def _baud(text: str, url: str) -> int:
    if not text.isdigit() or int(text) <= 0:
        raise LinkError(f"bad baud rate in {url!r}")
    return int(text)


class Transport(Protocol):
    """What the daemon needs from a byte link."""

    dropped: int  # received chunks dropped because the queue was full

    async def open(self) -> None: ...

    def kernel_dropped(self) -> int: ...

    def send(self, data: bytes) -> None: ...

    async def close(self) -> None: ...


def _offer(q: asyncio.Queue[bytes], data: bytes, owner: Any) -> None:
    try:
        q.put_nowait(data)
    except asyncio.QueueFull:
        owner.dropped += 1
        if owner.dropped in (1, 10, 100) or owner.dropped % 1000 == 0:
            log.warning("receive queue full: %d chunks dropped so far", owner.dropped)


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, owner: UdpTransport) -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.owner.peer = addr
        _offer(self.owner.queue, data, self.owner)

    def error_received(self, exc: Exception) -> None:
        log.debug("udp error: %s", exc)  # e.g. ECONNREFUSED on udpout before the peer listens


class UdpTransport:
    def __init__(self, ep: Endpoint, q: asyncio.Queue[bytes]) -> None:
        self.ep, self.queue = ep, q
        self.dropped = 0
        self.peer: tuple[str, int] | None = None if ep.kind == "udpin" else (ep.host, ep.port)
        self._tr: asyncio.DatagramTransport | None = None

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            if self.ep.kind == "udpin":
                tr, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(self.ep.host, self.ep.port)
                )
            else:
                tr, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=("0.0.0.0", 0)
                )
        except OSError as exc:
            raise LinkError(
                f"cannot open {self.ep.kind}:{self.ep.host}:{self.ep.port}: {exc}"
            ) from None
        self._tr = tr
        sock = tr.get_extra_info("socket")
        if sock is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
            except OSError as exc:  # a platform without it: the default buffer
                log.debug("SO_RCVBUF not set: %s", exc)

    def kernel_dropped(self) -> int:
        """Datagrams the kernel dropped for this socket (a full receive buffer)."""
        sock = self._tr.get_extra_info("socket") if self._tr is not None else None
        return udp_socket_drops(sock.fileno()) if sock is not None else 0

    @property
    def local_port(self) -> int:
        assert self._tr is not None
        port: int = self._tr.get_extra_info("sockname")[1]
        return port

    def send(self, data: bytes) -> None:
        if self._tr is not None and self.peer is not None and not self._tr.is_closing():
            self._tr.sendto(data, self.peer)

    async def close(self) -> None:
        if self._tr is not None:
            self._tr.close()
            self._tr = None


class _TcpProtocol(asyncio.Protocol):
    def __init__(self, owner: TcpTransport) -> None:
        self.owner = owner
        self.transport: asyncio.Transport | None = None
        self.lost = asyncio.get_running_loop().create_future()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        self.owner._current = self
        log.info("tcp connected: %s", transport.get_extra_info("peername"))

    def data_received(self, data: bytes) -> None:
        _offer(self.owner.queue, data, self.owner)

    def connection_lost(self, exc: Exception | None) -> None:
        if self.owner._current is self:
            self.owner._current = None
        if not self.lost.done():
            self.lost.set_result(None)
        log.info("tcp connection closed")


class TcpTransport:
    def __init__(self, ep: Endpoint, q: asyncio.Queue[bytes], retry_s: float = 1.0) -> None:
        self.ep, self.queue, self.retry_s = ep, q, retry_s
        self.dropped = 0
        self._current: _TcpProtocol | None = None
        self._server: asyncio.Server | None = None
        self._task: asyncio.Task[None] | None = None

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        if self.ep.kind == "tcpin":
            try:
                self._server = await loop.create_server(
                    lambda: _TcpProtocol(self), self.ep.host, self.ep.port
                )
            except OSError as exc:
                raise LinkError(
                    f"cannot listen on tcpin:{self.ep.host}:{self.ep.port}: {exc}"
                ) from None
        else:
            self._task = asyncio.create_task(self._connect_loop(), name="tcp-connect")

    async def _connect_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                _, proto = await loop.create_connection(
                    lambda: _TcpProtocol(self), self.ep.host, self.ep.port
                )
            except OSError as exc:
                log.debug("tcp connect %s:%d failed: %s", self.ep.host, self.ep.port, exc)
                await asyncio.sleep(self.retry_s)
                continue
            await proto.lost
            await asyncio.sleep(self.retry_s)

    def kernel_dropped(self) -> int:
        return 0  # TCP does not drop: a slow reader slows the sender

    def send(self, data: bytes) -> None:
        cur = self._current
        if cur is not None and cur.transport is not None and not cur.transport.is_closing():
            cur.transport.write(data)

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
            self._task = None
        if self._current is not None and self._current.transport is not None:
            self._current.transport.close()
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None


class SerialTransport:
    """pymavlink's serial port in one thread; the loop only sees whole chunks through the queue."""

    def __init__(self, ep: Endpoint, q: asyncio.Queue[bytes]) -> None:
        self.ep, self.queue = ep, q
        self.dropped = 0
        self._out: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._conn: Any = None

    async def open(self) -> None:
        from pymavlink import mavutil  # only serial links need mavutil

        loop = asyncio.get_running_loop()
        try:
            self._conn = await asyncio.to_thread(
                mavutil.mavlink_connection, self.ep.device, baud=self.ep.baud, autoreconnect=True
            )
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open serial {self.ep.device}: {exc}") from None
        self._thread = threading.Thread(target=self._run, args=(loop,), name="serial", daemon=True)
        self._thread.start()

    def _run(self, loop: asyncio.AbstractEventLoop) -> None:
        conn = self._conn
        while not self._stop.is_set():
            try:
                while True:
                    conn.write(self._out.get_nowait())
            except queue.Empty:
                pass
            try:
                data = conn.recv(512)
            except OSError as exc:
                log.warning("serial read failed: %s", exc)
                time.sleep(0.5)
                continue
            if data:
                loop.call_soon_threadsafe(_offer, self.queue, bytes(data), self)
            else:
                time.sleep(0.005)

    def kernel_dropped(self) -> int:
        return 0  # bytes lost on a serial line show as parse errors

    def send(self, data: bytes) -> None:
        self._out.put(data)

    async def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 2.0)
            self._thread = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None


def udp_socket_drops(fd: int, proc: Path = Path("/proc/net")) -> int:
    """The kernel's drop counter of the UDP socket ``fd`` (the last column of its row in
    ``/proc/net/udp`` or ``udp6``, found by the socket's inode); 0 where there is none."""
    try:
        inode = os.fstat(fd).st_ino
    except OSError:
        return 0
    for name in ("udp", "udp6"):
        try:
            lines = (proc / name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if len(cols) >= 13 and cols[9] == str(inode):
                try:
                    return int(cols[-1])
                except ValueError:
                    return 0
    return 0


def open_transport(
    url: str, q: asyncio.Queue[bytes], default_baud: int = DEFAULT_BAUD
) -> Transport:
    ep = parse_url(url, default_baud)
    if ep.kind in ("udpin", "udpout"):
        return UdpTransport(ep, q)
    if ep.kind in ("tcp", "tcpin"):
        return TcpTransport(ep, q)
    return SerialTransport(ep, q)


def read_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 signing key: raw bytes, or 64 hex digits, or base64 text."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"link.signing_key_file: {p}: {exc.strerror}") from None
    if len(raw) == 32:
        return raw
    text = raw.decode("ascii", errors="replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    try:
        key = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        key = b""
    if len(key) == 32:
        return key
    raise ConfigError(
        f"link.signing_key_file: {p} does not hold a 32-byte key (raw, hex or base64)"
    )


class MavCodec:
    """Sans-IO MAVLink 2: ``feed(bytes) -> messages``; ``encode(msg) -> bytes`` as our component.

    With a signing key every message we send is signed, and every message received must carry a
    valid signature: unsigned (MAVLink 1 included), forged, tampered and replayed messages are
    dropped and counted in ``parse_errors``. A forged message cannot move a stream's timestamp
    (the signature is checked before the timestamp is taken, unlike pymavlink's own check)."""

    def __init__(
        self,
        src_system: int = 1,
        src_component: int = MAV_COMP_ID_ONBOARD_COMPUTER,
        signing_key: bytes | None = None,
    ) -> None:
        self.mav = mavlink2.MAVLink(None, src_system, src_component)
        self.mav.robust_parsing = True
        self.parse_errors = 0
        if signing_key is not None:
            s = self.mav.signing
            s.secret_key = signing_key
            s.sign_outgoing = True
            s.link_id = 0
            s.timestamp = int((time.time() - SIGNING_EPOCH_S) * 100_000)
            s.allow_unsigned_callback = None  # an unsigned message is rejected
            self.mav.check_signature = self._check_signature

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's rule (timestamps of a stream only go up; a new stream at most a minute
        behind ours), with the signature checked first."""
        s = self.mav.signing
        h = hashlib.sha256()
        h.update(s.secret_key)
        h.update(msgbuf[:-6])
        if not hmac.compare_digest(h.digest()[:6], bytes(msgbuf[-6:])):
            return False
        tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = tlow + (thigh << 32)
        key = (msgbuf[-13], src_system, src_component)
        last = s.stream_timestamps.get(key)
        if last is not None and timestamp <= last:
            return False  # replayed or reordered
        if last is None and timestamp + 6_000_000 < s.timestamp:
            return False  # a new stream too far in the past
        s.stream_timestamps[key] = timestamp
        s.timestamp = max(s.timestamp, timestamp)
        return True

    @property
    def src_system(self) -> int:
        return int(self.mav.srcSystem)

    def set_system(self, system_id: int) -> None:
        self.mav.srcSystem = system_id

    def feed(self, data: bytes) -> list[MAVLinkMessage]:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink2.MAVError as exc:
            self.parse_errors += 1
            log.debug("mavlink parse error: %s", exc)
            return []
        good = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.parse_errors += 1
            else:
                good.append(m)
        return good

    def encode(self, msg: MAVLinkMessage) -> bytes:
        data: bytes = msg.pack(self.mav)
        return data


__all__ = [
    "Endpoint",
    "MavCodec",
    "SerialTransport",
    "TcpTransport",
    "Transport",
    "UdpTransport",
    "mavlink2",
    "open_transport",
    "parse_url",
    "read_signing_key",
]
