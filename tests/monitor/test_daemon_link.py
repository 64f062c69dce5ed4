"""Link layer and MAVLink outputs: URL parsing, sans-IO codec (parse errors, signing), real UDP and
TCP transports on 127.0.0.1, STATUSTEXT rate limiting and message builders."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import math
import os
import socket
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from monitor.daemon import mavout
from monitor.daemon.link import (
    MavCodec,
    SerialTransport,
    TcpTransport,
    UdpTransport,
    parse_url,
    read_signing_key,
    udp_socket_drops,
)
from monitor.decision import RotorState, Transition
from monitor.errors import ConfigError, LinkError


@pytest.mark.parametrize(
    ("url", "kind", "host", "port", "device", "baud"),
    [
        ("udpin:0.0.0.0:14550", "udpin", "0.0.0.0", 14550, "", 57600),
        ("udpin::14550", "udpin", "0.0.0.0", 14550, "", 57600),
        ("udpout:127.0.0.1:14551", "udpout", "127.0.0.1", 14551, "", 57600),
        ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760, "", 57600),
        ("tcpin:0.0.0.0:5762", "tcpin", "0.0.0.0", 5762, "", 57600),
        ("/dev/ttyACM0,921600", "serial", "", 0, "/dev/ttyACM0", 921600),
        ("/dev/serial0", "serial", "", 0, "/dev/serial0", 57600),
        ("serial:/dev/ttyUSB0:115200", "serial", "", 0, "/dev/ttyUSB0", 115200),
    ],
)
def test_parse_url(url: str, kind: str, host: str, port: int, device: str, baud: int) -> None:
    ep = parse_url(url)
    assert (ep.kind, ep.host, ep.port, ep.device, ep.baud) == (kind, host, port, device, baud)


@pytest.mark.parametrize("url", ["udpin:host", "tcp:1.2.3.4:99999", "http://x", "/dev/tty,fast"])
def test_bad_urls(url: str) -> None:
    with pytest.raises(LinkError):
        parse_url(url)


def _hb_bytes(system: int = 1) -> bytes:
    m = mav2.MAVLink(None, system, 1)
    hb = mav2.MAVLink_heartbeat_message(13, 3, 128, 0, 4, 3)
    data: bytes = hb.pack(m)
    return data


def test_codec_counts_corrupt_frames_and_keeps_going() -> None:
    codec = MavCodec()
    good = _hb_bytes()
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF  # CRC broken
    msgs = codec.feed(good + bytes(corrupt) + b"\x00\x01garbage" + good)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
    assert codec.parse_errors >= 1
    # split across chunks, as UDP/TCP may deliver
    assert codec.feed(good[:5]) == []
    assert [m.get_type() for m in codec.feed(good[5:])] == ["HEARTBEAT"]


def test_signing_key_formats_and_signed_output(tmp_path: Path) -> None:
    key = bytes(range(32))
    raw, hexf, b64 = tmp_path / "k.raw", tmp_path / "k.hex", tmp_path / "k.b64"
    raw.write_bytes(key)
    hexf.write_text(key.hex() + "\n")
    b64.write_text(base64.b64encode(key).decode())
    assert read_signing_key(raw) == read_signing_key(hexf) == read_signing_key(b64) == key
    bad = tmp_path / "bad"
    bad.write_text("short")
    with pytest.raises(ConfigError, match="link.signing_key_file"):
        read_signing_key(bad)
    codec = MavCodec(1, 191, key)
    data = codec.encode(mavout.heartbeat())
    assert data[0] == 0xFD and data[2] & 0x01  # MAVLink 2, signed flag
    rx = mav2.MAVLink(None, 2, 1)
    rx.signing.secret_key = key
    rx.signing.allow_unsigned_callback = None
    msgs = rx.parse_buffer(data)
    assert msgs and msgs[0].get_type() == "HEARTBEAT" and rx.signing.goodsig_count == 1
    wrong = mav2.MAVLink(None, 2, 1)
    wrong.signing.secret_key = bytes(32)
    wrong.robust_parsing = True
    assert [m.get_type() for m in wrong.parse_buffer(data) or []] != ["HEARTBEAT"]


def test_udp_transport_round_trip() -> None:
    async def go() -> tuple[bytes, bytes]:
        q: asyncio.Queue[bytes] = asyncio.Queue(maxsize=16)
        tr = UdpTransport(parse_url("udpin:127.0.0.1:0"), q)
        await tr.open()
        peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        peer.bind(("127.0.0.1", 0))
        peer.setblocking(False)
        peer.sendto(b"ping", ("127.0.0.1", tr.local_port))
        got = await asyncio.wait_for(q.get(), 2.0)
        tr.send(b"pong")  # replies go to the last sender
        loop = asyncio.get_running_loop()
        back = await asyncio.wait_for(loop.sock_recv(peer, 100), 2.0)
        peer.close()
        await tr.close()
        return got, back

    assert asyncio.run(go()) == (b"ping", b"pong")


def test_udp_queue_full_drops_and_counts() -> None:
    async def go() -> int:
        q: asyncio.Queue[bytes] = asyncio.Queue(maxsize=16)
        tr = UdpTransport(parse_url("udpin:127.0.0.1:0"), q)
        await tr.open()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
            for _ in range(40):
                peer.sendto(b"x", ("127.0.0.1", tr.local_port))
        for _ in range(1000):  # until all 40 datagrams are queued or dropped (10 s at most)
            if q.qsize() + tr.dropped >= 40:
                break
            await asyncio.sleep(0.01)
        await tr.close()
        return tr.dropped

    assert asyncio.run(go()) == 24


def test_udp_kernel_drops_are_counted() -> None:
    """A starved reader (the loop blocked while a peer floods) loses datagrams in the kernel's
    socket buffer before they reach the queue: ``kernel_dropped`` reads the kernel's count."""

    async def go() -> tuple[int, int]:
        q: asyncio.Queue[bytes] = asyncio.Queue(maxsize=16)
        tr = UdpTransport(parse_url("udpin:127.0.0.1:0"), q)
        await tr.open()
        before = tr.kernel_dropped()
        payload = b"x" * 1400
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
            for _ in range(20_000):  # 28 MB: more than any receive buffer the kernel grants
                peer.sendto(payload, ("127.0.0.1", tr.local_port))
        after = tr.kernel_dropped()
        await tr.close()
        return before, after

    if not Path("/proc/net/udp").exists():
        pytest.skip("no /proc/net/udp on this system")
    before, after = asyncio.run(go())
    assert before == 0
    assert after > 0


def test_udp_socket_drops_reads_the_socket_row(tmp_path: Path) -> None:
    """The drop counter is the last column of the socket's row, found by its inode."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        inode = os.fstat(sock.fileno()).st_ino
        head = "  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops"
        row = f" 1: 0100007F:3039 00000000:0000 07 00000000:00000000 00:00000000 00000000  1000        0 {inode} 2 0000000000000000 37"
        other = " 2: 0100007F:3040 00000000:0000 07 00000000:00000000 00:00000000 00000000  1000        0 1 2 0000000000000000 99"
        (tmp_path / "udp").write_text("\n".join([head, other, row]) + "\n")
        assert udp_socket_drops(sock.fileno(), proc=tmp_path) == 37
        (tmp_path / "udp").write_text(head + "\n" + other + "\n")
        assert udp_socket_drops(sock.fileno(), proc=tmp_path) == 0


def test_tcp_client_reconnects_to_a_real_server() -> None:
    async def go() -> list[bytes]:
        got: list[bytes] = []
        conns: list[asyncio.StreamWriter] = []

        async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            conns.append(writer)
            writer.write(b"hello%d" % len(conns))
            await writer.drain()

        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        q: asyncio.Queue[bytes] = asyncio.Queue(maxsize=16)
        tr = TcpTransport(parse_url(f"tcp:127.0.0.1:{port}"), q, retry_s=0.05)
        await tr.open()
        got.append(await asyncio.wait_for(q.get(), 2.0))
        conns[0].close()  # the server drops us: the client connects again
        got.append(await asyncio.wait_for(q.get(), 2.0))
        await tr.close()
        for w in conns:
            w.close()
            with contextlib.suppress(ConnectionError):
                await w.wait_closed()
        server.close()
        await server.wait_closed()
        return got

    assert asyncio.run(go()) == [b"hello1", b"hello2"]


def test_statustext_limiter_merges_and_prioritises() -> None:
    lim = mavout.StatusLimiter(1.0)
    lim.offer("rotor3", mav2.MAV_SEVERITY_WARNING, "FDI: rotor 3 damage 6% (warning)")
    assert lim.due(10.0) == [(4, "FDI: rotor 3 damage 6% (warning)")]
    lim.offer("rotor3", mav2.MAV_SEVERITY_WARNING, "a")
    lim.offer("monitor", mav2.MAV_SEVERITY_INFO, "b")
    lim.offer("rotor3", mav2.MAV_SEVERITY_CRITICAL, "c")  # replaces "a"
    assert lim.due(10.5) == []  # rate limit
    assert lim.due(11.0) == [(2, "c")]  # the most severe first
    assert lim.due(11.5) == []
    assert lim.due(12.1) == [(6, "b")]
    assert lim.merged == 1


def test_message_builders() -> None:
    tr = Transition(12.0, 3, RotorState.HEALTHY, RotorState.SUSPECT, 0.1234)
    sev, text = mavout.transition_text(tr)
    assert (sev, text) == (mav2.MAV_SEVERITY_WARNING, "FDI: rotor 3 damage 12% (warning)")
    crit = Transition(12.0, 5, RotorState.SUSPECT, RotorState.FAULT, 0.2)
    assert mavout.transition_text(crit) == (
        mav2.MAV_SEVERITY_CRITICAL,
        "FDI: rotor 5 damage 20% (critical)",
    )
    nv = mavout.named_values(1234, [0.0, 0.1, 0.0, 0.0, 0.0, 0.2], 6)
    names = [m.name.decode() if isinstance(m.name, bytes) else m.name for m in nv]
    assert names == [f"FDI_R{i}" for i in range(1, 7)] + ["FDI_MAX", "FDI_ROTOR"]
    assert [round(m.value, 3) for m in nv] == [0.0, 10.0, 0.0, 0.0, 0.0, 20.0, 20.0, 6.0]
    unknown = mavout.named_values(1234, None, 0)
    assert all(math.isnan(m.value) for m in unknown[:7]) and unknown[7].value == 0.0
    cmd = mavout.set_message_interval(1, 1, 30, 10.0)
    assert cmd.command == mav2.MAV_CMD_SET_MESSAGE_INTERVAL and cmd.param2 == 100000.0
    hb = mavout.heartbeat()
    assert hb.type == mav2.MAV_TYPE_ONBOARD_CONTROLLER


def test_serial_transport_on_a_pty() -> None:
    """A pseudo-terminal stands in for the flight controller's serial port."""
    import os
    import tty

    master, slave = os.openpty()
    tty.setraw(master)
    name = os.ttyname(slave)

    async def go() -> tuple[list[str], bytes]:
        q: asyncio.Queue[bytes] = asyncio.Queue(maxsize=64)
        tr = SerialTransport(parse_url(f"{name},115200"), q)
        await tr.open()
        os.write(master, _hb_bytes() * 3)
        codec = MavCodec()
        msgs: list[str] = []
        while len(msgs) < 3:
            msgs += [m.get_type() for m in codec.feed(await asyncio.wait_for(q.get(), 5.0))]
        tr.send(b"out")
        loop = asyncio.get_running_loop()
        back = await asyncio.wait_for(loop.run_in_executor(None, os.read, master, 3), 5.0)
        await tr.close()
        return msgs, back

    try:
        msgs, back = asyncio.run(go())
    finally:
        os.close(master)
        os.close(slave)
    assert msgs == ["HEARTBEAT"] * 3
    assert back == b"out"
