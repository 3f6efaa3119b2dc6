"""``marv replay``: drive the simulated hull with a sea trial's logged inputs and score it.

Open loop: the logged throttle (``throttle_cmd``), reverse lever (``reverse_lever``, where logged)
and steering (``steering_angle`` as measured, or ``steering_cmd`` through the NCU model) are held
over each 0.05 s sample (zero-order hold)
and the hull starts from the logged north/east/yaw/u/v/r. The scores say how far the model is
from the boat: RMS velocity and heading errors over the whole run, the final position error,
and the 95th percentile of the position error at the end of 10 s windows restarted from the
logged state (a horizon that matters for guidance). Missing inputs (empty fields) hold the last
logged value; before the first one they are zero (throttle closed, steering straight).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from typing import Literal

import numpy as np

from marv_autopilot.core.model import THESIS_MODEL, VesselModel
from marv_autopilot.files.modelfile import describe_identity, load_model, model_identity
from marv_autopilot.files.segments import REVERSE_DEADBAND_PCT, Segment
from sitl.actuators import SteeringActuator, ThrottleActuator
from sitl.dynamics import VesselSim

STATE_COLUMNS = ("north", "east", "yaw", "u", "v", "r")
RESTART_WINDOW_S = 10.0

Steering = Literal["measured", "cmd"]


def held(values: np.ndarray) -> list[float]:
    """The input as it was held: NaN takes the last finite value, or 0 before the first."""
    out = []
    last = 0.0
    for x in values.tolist():
        if x == x:
            last = x
        out.append(last)
    return out


def reverse_input(segment: Segment) -> list[float]:
    """Per-sample reverse lever (%) as the bucket sees it: 0 below the lever's idle reading."""
    if "reverse_lever" not in segment:
        return [0.0] * len(segment.t)
    return [x if x > REVERSE_DEADBAND_PCT else 0.0 for x in held(segment["reverse_lever"])]


def _inputs(segment: Segment, steering: Steering, engine_tau_s: float, ts: float) -> tuple[list[float], list[float]]:
    """Per-sample throttle (%) and nozzle angle (deg) seen by the hull."""
    if "throttle_cmd" not in segment:
        raise ValueError(f"{segment.name}: no throttle_cmd column")
    throttle = held(segment["throttle_cmd"])
    if steering == "measured":
        if "steering_angle" not in segment:
            raise ValueError(f"{segment.name}: no steering_angle column")
        angle = held(segment["steering_angle"])
    elif steering == "cmd":
        cmd = segment["steering_cmd"] if "steering_cmd" in segment else np.array([])
        if not np.isfinite(cmd).any():
            raise ValueError(f"{segment.name}: no steering_cmd logged (a manual drive); use --steering measured")
        start = segment["steering_angle"] if "steering_angle" in segment else cmd
        ncu = SteeringActuator(held(start)[0])
        angle = []
        for c in held(cmd):             # the hull holds the mid-sample angle over the sample
            ncu.step(c, ts / 2.0)
            angle.append(ncu.angle_deg)
            ncu.step(c, ts / 2.0)
    else:
        raise ValueError(f"steering must be 'measured' or 'cmd', got {steering!r}")
    if engine_tau_s > 0.0:
        engine = ThrottleActuator(engine_tau_s, throttle[0])
        throttle = [engine.step(x, ts) for x in throttle]
    return throttle, angle


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _rms(e: np.ndarray) -> float:
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if len(e) else float("nan")


@dataclass(frozen=True)
class ReplayInputs:
    """A segment made ready to drive the hull: the logged state and the held inputs per sample."""

    name: str
    t: np.ndarray
    state: np.ndarray           # (n, 6) logged north, east, yaw, u, v, r
    finite: np.ndarray          # rows with a complete logged state
    throttle: list[float]       # % seen by the jet, per sample
    reverse: list[float]        # reverse lever % seen by the bucket, per sample
    angle: list[float]          # nozzle angle (deg) seen by the jet, per sample
    ts: float                   # sample period (s)
    n_sub: int                  # integration steps per sample

    @property
    def first(self) -> int:
        """The first sample with a complete logged state (where a replay can start)."""
        return int(np.argmax(self.finite))


def prepare_inputs(segment: Segment, steering: Steering = "measured", dt: float = 0.01,
                   engine_tau_s: float = 0.0) -> ReplayInputs:
    """Check ``segment`` and hold its inputs, once, for any number of replays (sysid replays many)."""
    if not (engine_tau_s >= 0.0):
        raise ValueError(f"engine lag must be >= 0 s, got {engine_tau_s!r}")
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    t = segment.t
    if len(t) < 2:
        raise ValueError(f"{segment.name}: too short to replay ({len(t)} samples)")
    ts = round(float(np.median(np.diff(t))), 6)   # the 0.05 s grid, without float dust
    n_sub = round(ts / dt)
    if n_sub < 1 or abs(n_sub * dt - ts) > 1e-9:
        raise ValueError(f"dt={dt} s must divide the segment's {ts:.3f} s sample period")
    missing = [c for c in STATE_COLUMNS if c not in segment]
    if missing:
        raise ValueError(f"{segment.name}: missing state column(s) {', '.join(missing)}")
    log = np.column_stack([segment[c] for c in STATE_COLUMNS])
    finite = np.isfinite(log).all(axis=1)
    if not finite.any():
        raise ValueError(f"{segment.name}: no sample with a complete logged state")
    throttle, angle = _inputs(segment, steering, engine_tau_s, ts)
    return ReplayInputs(segment.name, t, log, finite, throttle, reverse_input(segment), angle, ts, n_sub)


def simulate(inputs: ReplayInputs, model: VesselModel, start: int, stop: int,
             sim: VesselSim | None = None) -> np.ndarray:
    """Simulated (north, east, psi, u, v, r) at samples start..stop-1, started from the log at start."""
    if sim is None:
        sim = VesselSim(model, dt=inputs.ts / inputs.n_sub)
    s = inputs.state[start]
    sim.reset((s[0], s[1], s[2]), (s[3], s[4], s[5]), t=float(inputs.t[start]))
    out = np.empty((stop - start, 6))
    out[0] = s
    step = sim.step
    throttle, reverse, angle, n_sub = inputs.throttle, inputs.reverse, inputs.angle, inputs.n_sub
    for k, i in enumerate(range(start, stop - 1), start=1):
        thr, rev, st = throttle[i], reverse[i], angle[i]
        for _ in range(n_sub):
            step(thr, st, rev)
        out[k, :3] = sim.eta
        out[k, 3:] = sim.nu
    return out


def replay_segment(segment: Segment, model: VesselModel = THESIS_MODEL, steering: Steering = "measured",
                   dt: float = 0.01, engine_tau_s: float = 0.0) -> dict:
    """Replay ``segment`` through ``VesselSim`` and return the scores (see the module doc).

    ``engine_tau_s`` > 0 puts the throttle through the engine lag; 0 (the default) feeds the
    logged throttle straight to the jet, as the thesis model was fitted.
    """
    inputs = prepare_inputs(segment, steering, dt, engine_tau_s)
    t, log, finite, ts, n_sub, i0 = inputs.t, inputs.state, inputs.finite, inputs.ts, inputs.n_sub, inputs.first
    sim = VesselSim(model, dt=ts / n_sub)

    def run(start: int, stop: int) -> np.ndarray:
        return simulate(inputs, model, start, stop, sim)

    n = len(t)
    full = run(i0, n)
    ref = log[i0:]
    err_pos = np.hypot(full[:, 0] - ref[:, 0], full[:, 1] - ref[:, 1])
    last = np.flatnonzero(np.isfinite(err_pos))
    window = round(RESTART_WINDOW_S / ts)
    ends = []
    for start in range(i0, n - window, window):
        if finite[start] and np.isfinite(log[start + window, :2]).all():
            end = run(start, start + window + 1)[-1]
            ends.append(math.hypot(end[0] - log[start + window, 0], end[1] - log[start + window, 1]))
    return {
        "segment": segment.name,
        "steering": steering,
        "thrust_model": model.thrust_model,
        "dt": ts / n_sub,
        "duration_s": float(t[-1] - t[i0]),
        "rms_u": _rms(full[:, 3] - ref[:, 3]),
        "rms_v": _rms(full[:, 4] - ref[:, 4]),
        "rms_r": math.degrees(_rms(full[:, 5] - ref[:, 5])),
        "rms_yaw_deg": math.degrees(_rms(_wrap(full[:, 2] - ref[:, 2]))),
        "mean_u_err": float(np.nanmean(full[:, 3] - ref[:, 3])),
        "mean_r_err_deg_s": math.degrees(float(np.nanmean(full[:, 5] - ref[:, 5]))),
        "final_position_error_m": float(err_pos[last[-1]]) if len(last) else float("nan"),
        "max_position_error_m": float(np.nanmax(err_pos)) if len(last) else float("nan"),
        "restart10_p95_m": float(np.percentile(ends, 95)) if ends else float("nan"),
        "restart10_windows": len(ends),
    }


# --- the subcommand -------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("segment", metavar="LOG",
                        help="a sea-trial segment CSV, a ROS 2 bag folder or a MARV signal log")
    parser.add_argument("--model", metavar="FILE", help="vessel model file (YAML/JSON); default: the thesis model")
    parser.add_argument("--steering", choices=("measured", "cmd"), default="measured",
                        help="steering input: the measured angle, or steering_cmd through the NCU model")
    parser.add_argument("--engine-lag", type=float, default=0.0, metavar="S",
                        help="engine/jet time constant for the throttle (s); 0 = logged throttle straight")
    parser.add_argument("--dt", type=float, default=0.01, help="integration step (s), must divide 0.05")
    parser.add_argument("--start", type=float, metavar="S", help="replay from this time (s after the log's start)")
    parser.add_argument("--end", type=float, metavar="S", help="replay up to this time (s after the log's start)")
    parser.add_argument("--json", action="store_true", help="print the scores as JSON")


def run(args: argparse.Namespace) -> int:
    from marv_autopilot.files.logs import load_log

    try:
        model = load_model(args.model) if args.model else THESIS_MODEL
        segment = load_log(args.segment, args.start, args.end)
        result = replay_segment(segment, model, steering=args.steering, dt=args.dt,
                                engine_tau_s=args.engine_lag)
        identity = model_identity(args.model)
    except (OSError, ValueError, TypeError) as exc:
        print(f"marv replay: error: {exc}", file=sys.stderr)
        return 2
    if args.json:   # strict JSON: a score that cannot be computed (e.g. no full window) is null
        print(json.dumps({"model": identity} | {k: None if isinstance(v, float) and not math.isfinite(v) else v
                                                for k, v in result.items()}, indent=2))
    else:
        print(describe_identity(identity))
        width = max(map(len, result))
        for key, value in result.items():
            shown = f"{value:.3f}" if isinstance(value, float) else str(value)
            print(f"{key:<{width}}  {shown}")
    return 0
