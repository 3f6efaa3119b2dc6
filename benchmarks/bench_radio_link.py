"""A telemetry radio on loopback: connect, parameters, a 100-item mission both ways, then telemetry.

A shaper (a UDP relay on 127.0.0.1) stands for a 57 600 baud radio pair between a pymavlink ground
station and the vehicle (the in-process harness of ``tests/support/mavlink_harness.py``, its link
declared ``?radio=57600``): each direction carries at most 57 600 bit/s as a serial line does
(10 bits a byte: 5 760 bytes/s), queues at most ``--buffer`` bytes (what does not fit is dropped,
as a radio's full buffer drops), loses 2 % of the frames and delivers 50 ms after the last bit.
Like a SiK radio it tells the vehicle, once a second, how full its transmit buffer is
(RADIO_STATUS ``txbuf``, percent free), which is what the vehicle's stream back-off listens to.

The station runs the steps a ground station does at connect: first heartbeat, the full parameter
list (re-reading lost ones by index), a 100-item mission upload and download (re-sending on
time-outs), then ``--telemetry-s`` of telemetry at the vehicle's default rates (the station asks
for no streams). It prints the time of each step and the link's utilisation; telemetry must leave
at least 30 % of the downlink free.

    .venv/bin/python benchmarks/bench_radio_link.py [--telemetry-s 300] [--baud 57600] [--seed 1]
"""

from __future__ import annotations

import argparse
import collections
import random
import select
import socket
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # the repository root: `tests` is a package

from tests.support.mavlink_harness import HOME, VehicleHarness  # noqa: E402  (selects MAVLink 2)
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
N_ITEMS = 100
HEADROOM_MIN = 0.30
RADIO_SYSID, RADIO_COMPID = 51, 68   # what SiK radios put in their RADIO_STATUS


@dataclass
class Direction:
    """One way through the radio: the queue waiting for the line, and what passed."""

    queue: collections.deque = field(default_factory=collections.deque)
    queued_bytes: int = 0
    line_free_at: float = 0.0
    delivered_bytes: int = 0
    lost: int = 0
    overflowed: int = 0


class RadioShaper:
    """``with RadioShaper(vehicle_port) as radio:`` then a station sends to ``radio.port``."""

    def __init__(self, vehicle_port: int, baud: int = 57600, latency_s: float = 0.05, loss: float = 0.02,
                 buffer_bytes: int = 4096, seed: int = 1) -> None:
        self.bytes_per_s = baud / 10.0
        self.latency_s, self.loss, self.buffer_bytes = latency_s, loss, buffer_bytes
        self.rng = random.Random(seed)
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_side.bind(("127.0.0.1", 0))
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.port = self.client_side.getsockname()[1]
        self.client: tuple[str, int] | None = None
        self.up, self.down = Direction(), Direction()
        self._in_flight: list[tuple[float, str, bytes]] = []   # (arrival, direction, frame) after the line
        self._radio = mavutil.mavlink.MAVLink(None, RADIO_SYSID, RADIO_COMPID)
        self._next_status = 0.0
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="radio-shaper", daemon=True)

    def __enter__(self) -> "RadioShaper":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.client_side.close()
        self.vehicle_side.close()

    def counters(self) -> tuple[int, int]:
        with self.lock:
            return self.up.delivered_bytes, self.down.delivered_bytes

    def _accept(self, way: Direction, data: bytes) -> None:
        if way.queued_bytes + len(data) > self.buffer_bytes:
            way.overflowed += 1
            return
        way.queue.append(data)
        way.queued_bytes += len(data)

    def _serialise(self, way: Direction, name: str, now: float) -> None:
        """Move frames from the queue onto the line at its bit rate."""
        while way.queue:
            start = max(way.line_free_at, now - 0.001)
            if start > now:
                return
            data = way.queue.popleft()
            way.queued_bytes -= len(data)
            way.line_free_at = start + len(data) / self.bytes_per_s
            if self.rng.random() < self.loss:
                way.lost += 1
                continue
            self._in_flight.append((way.line_free_at + self.latency_s, name, data))

    def _deliver(self, now: float) -> None:
        keep = []
        for arrival, name, data in self._in_flight:
            if arrival > now:
                keep.append((arrival, name, data))
                continue
            try:
                if name == "up":
                    self.vehicle_side.sendto(data, self.vehicle)
                    self.up.delivered_bytes += len(data)
                elif self.client is not None:
                    self.client_side.sendto(data, self.client)
                    self.down.delivered_bytes += len(data)
            except OSError:
                pass
        self._in_flight = keep

    def _radio_status(self, now: float) -> None:
        """Once a second, as the vehicle's own radio would: how free its transmit buffer is."""
        if now < self._next_status:
            return
        self._next_status = now + 1.0
        free = 100 * (1 - self.down.queued_bytes / self.buffer_bytes)
        msg = M.MAVLink_radio_status_message(200, 190, int(free), 0, 0, self.down.overflowed & 0xFFFF, 0)
        try:
            self.vehicle_side.sendto(bytes(msg.pack(self._radio)), self.vehicle)
        except OSError:
            pass

    @staticmethod
    def _waiting(sock: socket.socket) -> list[tuple[bytes, tuple[str, int]]]:
        got = []
        while True:
            try:
                got.append(sock.recvfrom(65535, socket.MSG_DONTWAIT))
            except (BlockingIOError, InterruptedError):
                return got
            except OSError:
                return got

    def _run(self) -> None:
        socks = [self.client_side, self.vehicle_side]
        while not self._stop.is_set():
            try:
                ready, _w, _x = select.select(socks, [], [], 0.002)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            with self.lock:
                for sock in ready:   # all that waits: the socket's own buffer must not become the radio's
                    for data, addr in self._waiting(sock):
                        if sock is self.client_side:
                            self.client = addr
                            self._accept(self.up, data)
                        else:
                            self._accept(self.down, data)
                self._serialise(self.up, "up", now)
                self._serialise(self.down, "down", now)
                self._deliver(now)
                self._radio_status(now)


class Station:
    """A pymavlink ground station that retries as MAVProxy does on a lossy link."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="ardupilotmega", robust_parsing=True)
        self.mav = self.conn.mav
        self.counts: collections.Counter = collections.Counter()
        self._next_beat = 0.0

    def beat(self) -> None:
        now = time.monotonic()
        if now >= self._next_beat:
            self._next_beat = now + 1.0
            self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, kinds: set[str], timeout: float):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.beat()
            msg = self.conn.recv_match(blocking=True, timeout=min(0.1, max(0.001, end - time.monotonic())))
            if msg is None:
                continue
            self.counts[msg.get_type()] += 1
            if msg.get_type() in kinds and msg.get_srcSystem() == 1:
                return msg
        return None

    def connect(self, timeout: float = 30.0) -> None:
        if self.recv({"HEARTBEAT"}, timeout) is None:
            raise RuntimeError("no heartbeat from the vehicle")

    def parameters(self, timeout: float = 120.0) -> int:
        self.mav.param_request_list_send(1, 1)
        got: dict[int, float] = {}
        total = None
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.recv({"PARAM_VALUE"}, 1.0)
            if msg is not None:
                total = msg.param_count
                got[msg.param_index] = msg.param_value
            elif total is not None:   # a second of silence: read the missing ones by index
                for index in [i for i in range(total) if i not in got][:20]:
                    self.mav.param_request_read_send(1, 1, b"", index)
            else:
                self.mav.param_request_list_send(1, 1)
            if total is not None and len(got) == total:
                return total
        raise RuntimeError(f"parameters: {len(got)}/{total} after {timeout:g} s")

    def upload(self, n: int, timeout: float = 120.0) -> None:
        items = [self._item(i) for i in range(n)]
        self.mav.mission_count_send(1, 1, n, M.MAV_MISSION_TYPE_MISSION)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.recv({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}, 1.5)
            if msg is None:
                self.mav.mission_count_send(1, 1, n, M.MAV_MISSION_TYPE_MISSION)   # the vehicle re-requests too
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type != M.MAV_MISSION_ACCEPTED:
                    raise RuntimeError(f"upload refused: {msg.type}")
                return
            self.mav.send(items[msg.seq])
        raise RuntimeError("upload timed out")

    def download(self, timeout: float = 120.0) -> int:
        end = time.monotonic() + timeout
        count = None
        while count is None and time.monotonic() < end:
            self.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
            msg = self.recv({"MISSION_COUNT"}, 1.5)
            count = msg.count if msg is not None else None
        got: set[int] = set()
        while count is not None and len(got) < count and time.monotonic() < end:
            seq = min(set(range(count)) - got)   # one at a time, as QGroundControl and MAVSDK ask
            self.mav.mission_request_int_send(1, 1, seq, M.MAV_MISSION_TYPE_MISSION)
            wait_end = time.monotonic() + 1.5
            while seq not in got and time.monotonic() < wait_end:
                msg = self.recv({"MISSION_ITEM_INT"}, wait_end - time.monotonic())
                if msg is not None and msg.seq < count:
                    got.add(msg.seq)
        if count is None or len(got) < count:
            raise RuntimeError(f"download: {len(got)}/{count}")
        self.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION)
        return count

    def _item(self, seq: int):
        lat = int(round((HOME[0] + seq * 1e-4) * 1e7))
        frame = M.MAV_FRAME_GLOBAL if seq == 0 else M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT   # seq 0: home
        return M.MAVLink_mission_item_int_message(1, 1, seq, frame, 16, int(seq == 0), 1,
                                                  0, 2.0, 0, 0, lat, int(round(HOME[1] * 1e7)), 0,
                                                  M.MAV_MISSION_TYPE_MISSION)

    def listen(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.recv(set(), min(1.0, end - time.monotonic()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--telemetry-s", type=float, default=300.0, help="seconds of telemetry (default 300)")
    ap.add_argument("--baud", type=int, default=57600)
    ap.add_argument("--latency-ms", type=float, default=50.0)
    ap.add_argument("--loss", type=float, default=0.02)
    ap.add_argument("--buffer", type=int, default=4096, help="radio transmit buffer, bytes")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    capacity = args.baud / 10.0
    with tempfile.TemporaryDirectory() as d, \
            VehicleHarness(Path(d), extra_urls=[f"udpin:127.0.0.1:0?radio={args.baud}"]) as harness, \
            RadioShaper(harness.endpoint.links[1].port, args.baud, args.latency_ms / 1000, args.loss, args.buffer,
                        args.seed) as radio:
        station = Station(radio.port)
        steps: list[tuple[str, float, int, int]] = []

        def step(name: str, work) -> None:
            up0, down0 = radio.counters()
            t0 = time.monotonic()
            work()
            up1, down1 = radio.counters()
            steps.append((name, time.monotonic() - t0, up1 - up0, down1 - down0))

        step("connect (first heartbeat)", station.connect)
        step("full parameter download", station.parameters)
        step(f"{N_ITEMS}-item mission upload", lambda: station.upload(N_ITEMS))
        step(f"{N_ITEMS}-item mission download", station.download)
        station.counts.clear()
        streams = harness.endpoint.telemetry.links[harness.endpoint.links[1]]
        slowdown0 = streams.slowdown_s
        step("telemetry at default rates", lambda: station.listen(args.telemetry_s))
        slowdown = streams.slowdown_s
    print(f"radio {args.baud} baud ({capacity:.0f} bytes/s each way), {args.latency_ms:g} ms latency, "
          f"{args.loss:.0%} loss, {args.buffer} byte buffer, seed {args.seed}")
    for name, seconds, up, down in steps:
        print(f"  {name:32s} {seconds:7.2f} s   down {down / seconds / capacity:5.1%}   "
              f"up {up / seconds / capacity:5.1%} of the link")
    name, seconds, up, down = steps[-1]
    used = down / seconds / capacity
    rates = ", ".join(f"{kind} {n / seconds:.1f}" for kind, n in sorted(station.counts.items()))
    print(f"  telemetry received (Hz): {rates}")
    print(f"  lost {radio.up.lost} up / {radio.down.lost} down, overflowed {radio.up.overflowed} up / "
          f"{radio.down.overflowed} down, stream slowdown {slowdown0 * 1000:.0f} ms "
          f"at the start of the telemetry, {slowdown * 1000:.0f} ms at its end")
    print(f"telemetry downlink utilisation {used:.1%}: headroom {1 - used:.1%} "
          f"({'ok' if 1 - used >= HEADROOM_MIN else 'BELOW'} the {HEADROOM_MIN:.0%} floor)")
    return 0 if 1 - used >= HEADROOM_MIN else 1


if __name__ == "__main__":
    sys.exit(main())
