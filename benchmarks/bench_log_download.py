"""Log download over the log protocol on loopback UDP: throughput, and what it costs the 50 Hz loop.

The vehicle is the real endpoint of ``tests/support/mavlink_harness.py`` stepped at 50 Hz, serving
a DataFlash signal log of ``--minutes`` of rows (the product's writer and layout). A pymavlink
ground station asks for the whole log as MAVProxy does and re-asks for what went missing. Printed:
the time and rate of the download, and the endpoint's ``tick`` time (the loop's MAVLink share)
idle and while the download runs, median / 99th percentile / max, in wall time and in the
thread's CPU time (on a loaded machine the wall maximum is the OS's doing, not the tick's).

    .venv/bin/python benchmarks/bench_log_download.py [--minutes 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # the repository root: `tests` is a package

from tests.support.mavlink_harness import Gcs, VehicleHarness  # noqa: E402

from marv_autopilot.files.dataflash import DataFlashLog  # noqa: E402
from marv_autopilot.files.runs import DATAFLASH_LOG  # noqa: E402
from mavlink.logs import CHUNK  # noqa: E402

RUN = "2026-12-24T10-31-05"


def write_log(folder: Path, minutes: float) -> Path:
    path = folder / RUN / DATAFLASH_LOG
    with DataFlashLog(path, queue_rows=1 << 20) as log:
        for i in range(int(minutes * 60 * 50)):
            t = i * 0.02
            log.write({"t": t, "mode": 10, "armed": True, "failsafe": False, "mission_seq": i // 500,
                       "mission_state": 2, "auto_12v": True, "logging_marker": 1, "mavlink_rejected": 0,
                       "source": 1, "trusted": True, "north": t, "east": -t, "psi": 0.1, "u": 4.0, "v": 0.0,
                       "r": 0.0, "lat": 57.6, "lon": 11.8, "speed_ref": 4.0, "psi_ref": 0.1, "xtrack": 0.2,
                       "wp_dist": 50.0, "throttle_cmd_pct": 30.0, "steering_cmd_deg": 1.0,
                       "steering_measured_deg": 1.0, "true_north": t, "true_east": -t, "true_psi": 0.1,
                       "true_u": 4.0, "true_v": 0.0, "true_r": 0.0, "throttle_actual_pct": 30.0,
                       "steering_actual_deg": 1.0})
    return path


def timed_ticks(harness: VehicleHarness) -> tuple[list[float], list[float]]:
    """Wrap the endpoint's tick to record how long each takes (seconds): wall time, and the
    thread's own CPU time (which leaves out the time the OS gave to other processes)."""
    samples: list[float] = []
    cpu: list[float] = []
    tick = harness.endpoint.tick

    def timed(t: float) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        tick(t)
        samples.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)

    harness.endpoint.tick = timed   # type: ignore[method-assign]
    return samples, cpu


def download(gcs: Gcs, size: int, timeout: float = 600.0) -> bytes:
    got: dict[int, bytes] = {}
    gcs.mav.log_request_data_send(1, 1, 1, 0, 0xFFFFFFFF)
    end = time.monotonic() + timeout
    chunks = (size + CHUNK - 1) // CHUNK
    while len(got) < chunks and time.monotonic() < end:
        m = gcs.conn.recv_match(type="LOG_DATA", blocking=True, timeout=1.0)
        if m is None:                            # a lull: ask again for the first gaps
            missing = [i for i in range(chunks) if i not in got][:20]
            for i in missing:
                gcs.mav.log_request_data_send(1, 1, 1, i * CHUNK, CHUNK)
            continue
        if m.count:
            got[m.ofs // CHUNK] = bytes(m.data[:m.count])
    gcs.mav.log_request_end_send(1, 1)
    return b"".join(got[i] for i in range(chunks))


def figures(samples: list[float]) -> str:
    s = sorted(samples)
    return (f"median {statistics.median(s) * 1e3:.3f} ms, p99 {s[int(len(s) * 0.99)] * 1e3:.3f} ms, "
            f"max {s[-1] * 1e3:.3f} ms ({len(s)} ticks)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=5.0, help="minutes of 50 Hz signal rows in the log")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "log"
        path = write_log(root, args.minutes)
        size = path.stat().st_size
        with VehicleHarness(Path(tmp) / "vehicle", log_root=root) as harness:
            samples, cpu = timed_ticks(harness)
            gcs = Gcs(harness.port)
            gcs.wait_vehicle()
            time.sleep(3.0)
            idle, idle_cpu = list(samples), list(cpu)
            samples.clear()
            cpu.clear()
            t0 = time.monotonic()
            data = download(gcs, size)
            dt = time.monotonic() - t0
            busy, busy_cpu = list(samples), list(cpu)
            gcs.close()
        ok = data == path.read_bytes()
        print(f"log of {args.minutes:g} min at 50 Hz: {size / 1e6:.2f} MB")
        print(f"download: {dt:.1f} s, {size / dt / 1e3:.1f} kB/s, {'identical' if ok else 'DIFFERENT'}")
        print(f"endpoint tick idle, wall:         {figures(idle)}")
        print(f"endpoint tick downloading, wall:  {figures(busy)}")
        print(f"endpoint tick idle, CPU:          {figures(idle_cpu)}")
        print(f"endpoint tick downloading, CPU:   {figures(busy_cpu)}")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
