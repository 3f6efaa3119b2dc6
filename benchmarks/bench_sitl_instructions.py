"""Instructions the lockstep SITL loop executes per simulated second, counted by valgrind's callgrind.

On a shared machine the real-time factor (``bench_sitl_rtf.py``) moves with the others' load;
an instruction count does not: two runs of the same code give the same figure to a few parts
in a million, so it tells whether a change made the loop cheaper or dearer. The stack is built
as ``bench_sitl_rtf.py`` builds it, then the run is made inside ``itertools.starmap`` and
callgrind counts only while ``starmap_next`` is on the stack (nothing in the loop uses starmap):
imports and start-up are left out. Needs ``valgrind`` on the PATH; a run takes some minutes.
"""

from __future__ import annotations

import argparse
import itertools
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def child(duration: float) -> None:
    """The run callgrind watches: built first (not counted), flown inside starmap (counted)."""
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=duration, mavlink=["udpout:127.0.0.1:14599"]))
    (report,) = itertools.starmap(sitl.run, [()])
    sitl.close()
    print(f"sim_time_s {report['sim_time_s']:.1f}  waypoints {report['waypoints_reached']}/{report['waypoints_total']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=90.0, help="simulated seconds (default 90)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.duration)
        return
    if shutil.which("valgrind") is None:
        sys.exit("bench_sitl_instructions: valgrind is not installed")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            ["valgrind", "--tool=callgrind", "--collect-atstart=no", "--toggle-collect=starmap_next",
             f"--callgrind-out-file={Path(tmp) / 'callgrind.out'}", sys.executable, __file__, "--child",
             "--duration", str(args.duration)], env=env, capture_output=True, text=True)
    found = re.search(r"Collected : (\d+)", proc.stderr)
    if proc.returncode != 0 or found is None:
        sys.exit(f"bench_sitl_instructions: the run failed:\n{proc.stdout}{proc.stderr[-2000:]}")
    count = int(found.group(1))
    print(proc.stdout.strip())
    print(f"loop_instructions {count}  ({count / args.duration / 1e6:.1f} M per simulated second, "
          f"{args.duration:g} s simulated)")


if __name__ == "__main__":
    main()
