"""What the boat's own sensors and the model can tell of the surge through a 30 s GNSS outage, at
best: the floor under ``bench_estimator_drift.py``'s surge drift, window by window.

Not an estimator. Each of the bench's windows is dead-reckoned in surge alone, with the logged
sway and heading standing in as if they were known exactly (so a figure here is the surge's share
only), three ways:

- ``accel``: the IMU's surge residual integrated from the logged speed at the window's start, with
  a constant bias equal to its mean over everything before the window (the most a filter can
  learn of a constant bias without hindsight), u_dot = f_x - g sin(theta) + r v + r^2 l_x - b;
- ``model``: the thesis model's open-loop speed under the logged throttle and steering, from the
  logged state at the window's start;
- ``blend``: the fixed blend w accel + (1 - w) model with the w, chosen *in hindsight* for each
  window, that drifts least: a floor no fixed weighting of the two can get under.

A window whose ``blend`` is over 10 m cannot be brought under 10 m by any constant bias and any
fixed trust in the model; what would is an accelerometer error that changes within the run
predicted from before the window, or a model that knows which side of the planing hump the hull
is on.

    .venv/bin/python benchmarks/bench_drift_floor.py [--only NAME]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_estimator_drift import DURATION_S, GOAL_M, segments_dir, windows  # noqa: E402

from marv_autopilot.core.estimation.ekf import GRAVITY  # noqa: E402
from marv_autopilot.core.installation import MARV_IMU_POSITION  # noqa: E402
from marv_autopilot.core.model import THESIS_MODEL  # noqa: E402
from marv_autopilot.files.segments import load_segment  # noqa: E402
from sitl.trial_replay import prepare_inputs, simulate  # noqa: E402


def along_track(t: np.ndarray, psi: np.ndarray, u_error: np.ndarray) -> np.ndarray:
    """NED position error (m) a surge error series makes along the logged heading."""
    dt = np.diff(t, prepend=t[0])
    return np.array([np.sum(u_error * np.cos(psi) * dt), np.sum(u_error * np.sin(psi) * dt)])


def best_blend(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """The w in [0, 1] that makes |w a + (1 - w) b| least, and that error: position errors are
    linear in the blended speed."""
    d = a - b
    w = float(np.clip(-(b @ d) / (d @ d), 0.0, 1.0)) if d @ d > 0 else 1.0
    return w, w * a + (1.0 - w) * b


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="only segments whose name contains this")
    args = ap.parse_args()
    lever = MARV_IMU_POSITION[0]
    print(f"{'segment':32s} {'start':>5s} {'accel':>6s} {'model':>6s} {'blend':>6s} {'w_acc':>5s}   surge drift at 30 s, m")
    rows = []
    for path in sorted(segments_dir().glob("*.csv")):
        if args.only and args.only not in path.name:
            continue
        seg = load_segment(path)
        inputs = prepare_inputs(seg, "measured")
        t, u, v, r, psi = (np.asarray(seg[k], float) for k in ("t", "u", "v", "r", "yaw"))
        residual = (np.asarray(seg["ax"], float) - GRAVITY * np.sin(np.asarray(seg["pitch"], float))
                    + r * v + r * r * lever - np.gradient(u, t))
        for start in windows(seg.duration_s):
            inside = (t >= start) & (t <= start + DURATION_S)
            ti = t[inside]
            bias = float(np.mean(residual[t < start]))
            u_accel = np.cumsum((residual[inside] - bias) * np.diff(ti, prepend=ti[0]))
            accel = along_track(ti, psi[inside], u_accel)
            i0 = int(np.searchsorted(inputs.t, start))
            i1 = min(len(inputs.t), int(np.searchsorted(inputs.t, start + DURATION_S)) + 1)
            u_model = np.interp(ti, inputs.t[i0:i1], simulate(inputs, THESIS_MODEL, i0, i1)[:, 3])
            model = along_track(ti, psi[inside], u_model - u[inside])
            w, blend = best_blend(accel, model)
            rows.append([np.linalg.norm(accel), np.linalg.norm(model), np.linalg.norm(blend)])
            print(f"{seg.name:32s} {start:5.0f} {rows[-1][0]:6.1f} {rows[-1][1]:6.1f} {rows[-1][2]:6.1f} {w:5.2f}")
    if not rows:
        print("no segment matched")
        return 1
    figures = np.array(rows)
    for k, label in enumerate(("accel, constant past bias", "thesis model open loop", "best fixed blend (hindsight)")):
        d = figures[:, k]
        print(f"{label}: under {GOAL_M:g} m {int(np.sum(d < GOAL_M))}/{len(d)}, median {np.median(d):.2f} m, "
              f"worst {np.max(d):.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
