"""MAVSDK and MAVProxy over the lossy link, 20 seeds each: success count, median and worst time.

The sessions of ``tests/test_mavlink_lossy_link.py`` (a 100-item mission uploaded and downloaded,
a float and an integer parameter set and read back) through ``tests/support/lossy_proxy.py`` at 20 %
loss, 5 % duplication and 5 % reordering both ways. A session succeeds if every operation
ends with the right values on both sides within its attempts; the retries it needed are
reported alongside.

    .venv/bin/python benchmarks/bench_lossy.py [--clients mavsdk mavproxy] [--seeds 20] [--items 100]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # the repository root: `tests` is a package

from tests import test_mavlink_lossy_link as lossy  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", nargs="+", default=["mavsdk", "mavproxy"], choices=["mavsdk", "mavproxy"])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--items", type=int, default=lossy.N_ITEMS)
    args = ap.parse_args()
    failed = 0
    for client in args.clients:
        run = lossy.mavsdk_session if client == "mavsdk" else lossy.mavproxy_session
        sessions = []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            with tempfile.TemporaryDirectory() as d:
                s = run(Path(d), seed, args.items)
            sessions.append(s)
            print(f"{client} seed {seed:3d}: {'ok  ' if s.ok else 'FAIL'} {s.seconds:6.1f} s  attempts {s.attempts}"
                  + (f"  {s.failure}" if s.failure else ""), flush=True)
        times = [s.seconds for s in sessions if s.ok]
        ok = len(times)
        first_try = sum(1 for s in sessions if s.ok and s.retried == 0)
        failed += len(sessions) - ok
        print(f"{client}: {ok}/{len(sessions)} sessions succeeded ({first_try} without any retry), "
              f"median {statistics.median(times) if times else float('nan'):.1f} s, "
              f"worst {max(times) if times else float('nan'):.1f} s, "
              f"retries {sum(s.retried for s in sessions)} in all", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
