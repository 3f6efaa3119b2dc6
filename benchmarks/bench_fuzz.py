"""The fuzz cases of ``tests/test_fuzz_decoders.py``, run long: cases per second and crashes found.

A crash is an exception out of ``AcuBridge.poll`` or ``SbgParser.feed``, a frame the bridge did
not count, a parser that will not resynchronise, a MAVLink handler that raised (the endpoint's
``errors``), or a vehicle that stops answering (a hang). Every case runs to the end; the first
few crashes are printed with their input. After the MAVLink run MAVSDK must still round-trip a
mission.

    .venv/bin/python benchmarks/bench_fuzz.py [--examples 3000] [--seed 1]
"""

from __future__ import annotations

import argparse
import socket
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # the repository root: `tests` is a package

import can  # noqa: E402
from hypothesis import HealthCheck, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from canbridge.acu import AcuBridge  # noqa: E402
from marv_autopilot.core.params import ParamStore  # noqa: E402
from tests import test_fuzz_decoders as fz  # noqa: E402
from tests.support.mavlink_harness import Gcs, VehicleHarness  # noqa: E402


class Tally:
    def __init__(self, name: str) -> None:
        self.name, self.cases, self.crashes, self.shown = name, 0, 0, 0
        self.t0 = time.perf_counter()

    def crash(self, what: str, case: object) -> None:
        self.crashes += 1
        if self.shown < 3:
            self.shown += 1
            print(f"  {self.name} crash: {what}\n    input: {case!r}"[:600])

    def report(self) -> None:
        dt = time.perf_counter() - self.t0
        print(f"{self.name:8s} {self.cases:7d} cases  {self.cases / dt:8.1f} cases/s  {self.crashes} crashes")


def run(strategy: st.SearchStrategy, body, examples: int, rng_seed: int, tally: Tally) -> None:
    @seed(rng_seed)
    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def case(value) -> None:
        tally.cases += 1
        try:
            body(value)
        except Exception as exc:  # counted, not raised: the run goes on to find the next one
            tally.crash(f"{type(exc).__name__}: {exc}", value)

    case()


def fuzz_mavlink(examples: int, rng_seed: int) -> Tally:
    tally = Tally("mavlink")
    with tempfile.TemporaryDirectory() as d, VehicleHarness(Path(d)) as harness:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe = Gcs(harness.port)
        probe.wait_vehicle()
        state = {"errors": 0}

        def body(datagrams: list[bytes]) -> None:
            fz.send_case(harness, sock, datagrams)
            if not fz.answers(probe):
                raise RuntimeError("vehicle stopped answering")
            with harness.lock:
                errors = harness.endpoint.errors
            if errors != state["errors"]:
                state["errors"] = errors
                raise RuntimeError("a MAVLink handler raised")

        run(st.lists(fz.datagrams(), min_size=1, max_size=6), body, examples, rng_seed, tally)
        tally.report()
        with harness.lock:
            print(f"         bad frames counted {harness.endpoint.bad_frames}, "
                  f"messages handled {sum(link.stats.received for link in harness.endpoint.links)}")
        settled = fz.settle_uploads(harness)
        try:
            fz.mavsdk_round_trip(harness.port)
            print(f"         afterwards: MAVSDK mission round trip OK (stalled uploads settled: {settled})")
        except Exception as exc:
            tally.crash(f"MAVSDK round trip after the run failed: {exc}", None)
        sock.close()
        probe.close()
    return tally


def fuzz_can(examples: int, rng_seed: int) -> Tally:
    tally = Tally("can")
    channel = f"bench-fuzz-{time.monotonic_ns()}"
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    tx = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    bridge = AcuBridge(bus, ParamStore())
    clock = iter(range(1, 10**9))
    run(st.lists(fz.can_frames(), min_size=1, max_size=20),
        lambda frames: fz.run_can_case(bridge, tx, frames, next(clock) * 0.01), examples, rng_seed, tally)
    tally.report()
    print(f"         counters {dict(bridge.counters)}")
    tx.shutdown()
    bus.shutdown()
    return tally


def fuzz_sbg(examples: int, rng_seed: int) -> Tally:
    tally = Tally("sbgecom")
    run(st.tuples(fz.sbg_streams(), st.lists(st.integers(0, 10_000), max_size=5)),
        lambda case: fz.check_sbg_case(*case), examples, rng_seed, tally)
    tally.report()
    return tally


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=3000, help="cases per decoder")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    tallies = [fuzz_sbg(args.examples, args.seed), fuzz_can(args.examples, args.seed),
               fuzz_mavlink(args.examples, args.seed)]
    total = sum(t.crashes for t in tallies)
    print(f"total: {sum(t.cases for t in tallies)} cases, {total} crashes")
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
