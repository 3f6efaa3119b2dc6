"""Mission transfer and parameter download times over loopback UDP, against the round-trip bound.

The mission protocol is one request per item, so an upload or download of n items (plus home)
cannot finish faster than about (n + 1) round trips; the parameter list is streamed, bounded by
the vehicle's pacing (``mavlink.params.STREAM_RATE_HZ``). The vehicle here is the real Vehicle,
ParamStore and MavlinkEndpoint of ``tests/support/mavlink_harness.py`` with event-driven I/O.

    .venv/bin/python benchmarks/bench_mavlink.py [--sizes 10 100 1000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # the repository root: `tests` is a package

from tests.support.mavlink_harness import HOME, Gcs, VehicleHarness  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from mavlink.params import STREAM_RATE_HZ  # noqa: E402

M = mavutil.mavlink
LAT0, LON0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)


def round_trip(gcs: Gcs, n: int = 50) -> float:
    """Median PARAM_REQUEST_READ -> PARAM_VALUE time: one protocol round trip."""
    samples = []
    for _ in range(n):
        gcs.drain()
        t0 = time.perf_counter()
        gcs.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
        if gcs.recv("PARAM_VALUE", 1.0) is not None:
            samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def pymavlink_items(n: int) -> list:
    return [M.MAVLink_mission_item_int_message(1, 1, i, 6, 16, 0, 1, 0, 2.0, 0, 0, LAT0 + 100 * i, LON0, 0, 0)
            for i in range(n)]


def pymavlink_upload(gcs: Gcs, items: list) -> float:
    t0 = time.perf_counter()
    gcs.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        msg = gcs.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 3.0)
        if msg is None:
            raise RuntimeError("upload stalled")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != 0:
                raise RuntimeError(f"upload refused: {msg.type}")
            return time.perf_counter() - t0
        gcs.mav.send(items[msg.seq])


def pymavlink_download(gcs: Gcs) -> tuple[float, int]:
    t0 = time.perf_counter()
    gcs.mav.mission_request_list_send(1, 1, 0)
    count = gcs.recv("MISSION_COUNT", 3.0).count
    for seq in range(count):
        gcs.mav.mission_request_int_send(1, 1, seq, 0)
        if gcs.recv("MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s) is None:
            raise RuntimeError(f"item {seq} never came")
    return time.perf_counter() - t0, count


def pymavlink_params(gcs: Gcs, total: int) -> float:
    t0 = time.perf_counter()
    gcs.mav.param_request_list_send(1, 1)
    seen: set[int] = set()
    while len(seen) < total:
        msg = gcs.recv("PARAM_VALUE", 3.0)
        if msg is None:
            raise RuntimeError("parameter stream stalled")
        seen.add(msg.param_index)
    return time.perf_counter() - t0


def mavsdk_run(port: int, sizes: list[int]) -> dict:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.mission_raw.mission_raw import MissionItem
    from mavsdk.plugins.param import Param

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
    system = sdk.first_autopilot(10.0)
    mission, param = MissionRaw(system), Param(system)
    out = {}
    try:
        for n in sizes:
            items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, LAT0, LON0, 0, 0)] + [
                MissionItem(i, 6, 16, 0, 1, 0, 2.0, 0, 0, LAT0 + 100 * i, LON0, 0, 0) for i in range(1, n)]
            t0 = time.perf_counter()
            mission.upload_mission(items)
            up = time.perf_counter() - t0
            t0 = time.perf_counter()
            got = mission.download_mission()
            down = time.perf_counter() - t0
            assert len(got) == n
            out[n] = (up, down)
        t0 = time.perf_counter()
        param.get_all_params()
        out["params"] = time.perf_counter() - t0
    finally:
        sdk.destroy()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d, VehicleHarness(Path(d)) as harness:
        gcs = Gcs(harness.port)
        gcs.wait_vehicle()
        rtt = round_trip(gcs)
        total_params = len(harness.params)
        print(f"loopback round trip (PARAM_REQUEST_READ -> PARAM_VALUE, median): {rtt * 1e3:.2f} ms")
        print(f"{'client':<10}{'items':>6}{'upload s':>10}{'download s':>12}{'bound s':>9}{'up/bound':>9}{'down/bound':>11}")
        for n in args.sizes:
            up = pymavlink_upload(gcs, pymavlink_items(n))
            down, count = pymavlink_download(gcs)
            assert count == n
            bound = (n + 1) * rtt
            print(f"{'pymavlink':<10}{n:>6}{up:>10.3f}{down:>12.3f}{bound:>9.3f}{up / bound:>9.1f}{down / bound:>11.1f}")
        params_py = pymavlink_params(gcs, total_params)
        gcs.close()
        sdk = mavsdk_run(harness.port, args.sizes)
        for n in args.sizes:
            up, down = sdk[n]
            bound = (n + 1) * rtt
            print(f"{'MAVSDK':<10}{n:>6}{up:>10.3f}{down:>12.3f}{bound:>9.3f}{up / bound:>9.1f}{down / bound:>11.1f}")
        pace = total_params / STREAM_RATE_HZ
        print(f"full parameter download ({total_params} params): pymavlink {params_py:.3f} s, "
              f"MAVSDK {sdk['params']:.3f} s (stream pacing bound {pace:.3f} s at {STREAM_RATE_HZ:g}/s)")
        print("bound = (n + 1) x the pymavlink round trip; MAVSDK's own round trip is shorter (C++ client), and "
              "each upload includes the fsync'd atomic write of the mission store before the final ACK")
        if harness.endpoint.errors:
            print(f"endpoint handler errors: {harness.endpoint.errors}")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
