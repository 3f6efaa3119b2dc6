"""A lossy UDP link on loopback: a proxy between one MAVLink client and the vehicle.

The client talks to ``proxy.port`` as if it were the vehicle; the proxy forwards each datagram
to the vehicle (and the vehicle's answers back) after dropping, duplicating, delaying and
reordering it at the set rates. Every decision comes from a seeded generator per direction, so
a seed gives the same sequence of fates to the same sequence of datagrams. The proxy runs in
its own thread and stops by itself after ``lifetime_s`` wall seconds, so a hung test cannot
leave it forwarding forever.
"""

from __future__ import annotations

import heapq
import itertools
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Impairment:
    """Per-direction fates of a datagram: probabilities in [0, 1], delays in seconds."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_s: tuple[float, float] = (0.0, 0.0)    # uniform base latency
    reorder_delay_s: float = 0.03                 # extra hold that lets later datagrams overtake

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} {p}: a probability must be within 0..1")
        lo, hi = self.delay_s
        if not 0.0 <= lo <= hi or self.reorder_delay_s < 0.0:
            raise ValueError(f"delay {self.delay_s} / reorder delay {self.reorder_delay_s}: need 0 <= lo <= hi")


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0


@dataclass
class ProxyStats:
    up: DirectionStats = field(default_factory=DirectionStats)     # client -> vehicle
    down: DirectionStats = field(default_factory=DirectionStats)   # vehicle -> client


class LossyProxy:
    """``with LossyProxy(vehicle_port, Impairment(loss=0.2), seed=3) as p:`` then connect to ``p.port``.

    One client at a time: the last address heard on ``port`` receives the vehicle's datagrams.
    """

    def __init__(self, vehicle_port: int, up: Impairment, down: Impairment | None = None, seed: int = 0,
                 lifetime_s: float = 300.0, host: str = "127.0.0.1") -> None:
        self.vehicle = (host, vehicle_port)
        self.impairments = {"up": up, "down": down if down is not None else up}
        self._rng = {"up": random.Random(f"{seed}/up"), "down": random.Random(f"{seed}/down")}
        self.stats = ProxyStats()
        self.lifetime_s = lifetime_s
        self.client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_side.bind((host, 0))
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind((host, 0))
        self.port = self.client_side.getsockname()[1]
        self._client: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, str, bytes]] = []   # (due, order, direction, datagram)
        self._order = itertools.count()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)

    @property
    def url(self) -> str:
        """pymavlink/MAVProxy URL for a client (MAVSDK: ``udpout://127.0.0.1:<port>``)."""
        return f"udpout:127.0.0.1:{self.port}"

    def start(self) -> "LossyProxy":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5)
        self.client_side.close()
        self.vehicle_side.close()

    def __enter__(self) -> "LossyProxy":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------------------------
    def _fate(self, direction: str, data: bytes, now: float) -> None:
        """Decide what happens to one datagram and queue its copies."""
        imp, rng = self.impairments[direction], self._rng[direction]
        stats: DirectionStats = getattr(self.stats, direction)
        stats.received += 1
        # draw every number for every datagram so one fate never shifts the next datagram's
        lost, dup, reorder = rng.random() < imp.loss, rng.random() < imp.duplicate, rng.random() < imp.reorder
        delay = rng.uniform(*imp.delay_s)
        dup_gap = rng.uniform(0.0, imp.reorder_delay_s)
        if lost:
            stats.dropped += 1
            return
        if reorder:
            stats.reordered += 1
            delay += imp.reorder_delay_s
        heapq.heappush(self._queue, (now + delay, next(self._order), direction, data))
        if dup:
            stats.duplicated += 1
            heapq.heappush(self._queue, (now + delay + dup_gap, next(self._order), direction, data))

    def _deliver(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _due, _n, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "up":
                    self.vehicle_side.sendto(data, self.vehicle)
                elif self._client is not None:
                    self.client_side.sendto(data, self._client)
                else:
                    continue
            except OSError:   # the far end is gone (ICMP unreachable): that datagram is lost
                continue
            getattr(self.stats, direction).delivered += 1

    def _run(self) -> None:
        end = time.monotonic() + self.lifetime_s
        socks = [self.client_side, self.vehicle_side]
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= end:
                    break
                timeout = 0.05 if not self._queue else max(0.0, min(0.05, self._queue[0][0] - now))
                ready, _w, _x = select.select(socks, [], [], timeout)
                now = time.monotonic()
                for sock in ready:
                    try:
                        data, addr = sock.recvfrom(65535)
                    except OSError:
                        continue
                    if sock is self.client_side:
                        self._client = addr
                        self._fate("up", data, now)
                    else:
                        self._fate("down", data, now)
                self._deliver(time.monotonic())
        except (OSError, ValueError):   # sockets closed by stop() from another thread
            pass
        finally:
            self._stop.set()
