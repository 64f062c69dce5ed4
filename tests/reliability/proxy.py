"""A lossy UDP proxy on 127.0.0.1 between a MAVLink vehicle and the monitor, for link-fault tests.

The vehicle sends to ``proxy.port``; datagrams go on to the monitor's ``udpin`` port and the
monitor's replies come back to the vehicle. Each direction suffers ``loss`` (independent, or in
bursts: after a lost datagram the next is lost with ``burst``), ``duplicate`` (sent twice) and
``reorder`` (held back and sent after the next). ``drop_all`` (set and cleared by the test) cuts
the link in both directions. Counters say what happened to every datagram.
"""

from __future__ import annotations

import random
import socket
import threading
from dataclasses import dataclass, field


@dataclass
class Impairment:
    loss: float = 0.0
    burst: float = 0.0  # P(lose | the previous datagram was lost)
    duplicate: float = 0.0
    reorder: float = 0.0


@dataclass
class Counts:
    passed: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    cut: int = 0
    by_direction: dict[str, int] = field(default_factory=dict)


class LossyProxy:
    def __init__(self, monitor_port: int, impairment: Impairment | None = None, seed: int = 1):
        self.monitor = ("127.0.0.1", monitor_port)
        self.imp = impairment or Impairment()
        self.rng = random.Random(seed)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = int(self.sock.getsockname()[1])
        self.vehicle: tuple[str, int] | None = None
        self.drop_all = threading.Event()
        self.counts = Counts()
        self._held: dict[str, tuple[bytes, tuple[str, int]] | None] = {"up": None, "down": None}
        self._last_lost = {"up": False, "down": False}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)

    def start(self) -> LossyProxy:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.sock.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if addr == self.monitor:
                if self.vehicle is not None:
                    self._forward("down", data, self.vehicle)
            else:
                self.vehicle = addr
                self._forward("up", data, self.monitor)

    def _forward(self, way: str, data: bytes, to: tuple[str, int]) -> None:
        c, imp, rng = self.counts, self.imp, self.rng
        c.by_direction[way] = c.by_direction.get(way, 0) + 1
        if self.drop_all.is_set():
            c.cut += 1
            return
        p_loss = imp.burst if self._last_lost[way] and imp.burst else imp.loss
        if rng.random() < p_loss:
            self._last_lost[way] = True
            c.lost += 1
            return
        self._last_lost[way] = False
        if self._held[way] is None and rng.random() < imp.reorder:
            self._held[way] = (data, to)
            c.reordered += 1
            return
        self._send(data, to)
        if rng.random() < imp.duplicate:
            self._send(data, to)
            c.duplicated += 1
        held, self._held[way] = self._held[way], None
        if held is not None:
            self._send(*held)

    def _send(self, data: bytes, to: tuple[str, int]) -> None:
        try:
            self.sock.sendto(data, to)
            self.counts.passed += 1
        except OSError:
            pass
