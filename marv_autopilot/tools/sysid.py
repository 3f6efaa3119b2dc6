"""System identification: fit the shared ``VesselModel`` to logged runs by least squares.

The fit compares the simulated and the logged response (surge u, sway v, yaw rate r). Two kinds
of window, which can be mixed: the whole run replayed open loop from its first logged state
(``whole_run``), which is exactly what ``marv replay`` scores and what the model is judged on,
and short windows restarted from the logged state (``make_windows``), which see the short-term
dynamics without one early error dominating everything after it. Velocities (unlike heading and
position) do not drift without bound open loop, so the whole-run fit is well posed; the
restarted windows add the transients back as a second opinion. The simulator is passed in
(``Simulator``): the core never imports ``sitl``, and the edges (``marv sysid``) hand it
``sitl.trial_replay.simulate``.

Residuals are weighted by what a model good enough for controller design must reach
(0.5 m/s in u, 3 deg/s in r), so one unit of cost means the same in both; the logged sway is
over ground and carries the current and the INS heading error, so it gets a looser 1.5 m/s.
Parameters are bounded to physically sensible ranges, and penalties keep the drag a resistance
(F_d(u)/u > 0 over the speed range) that grows with speed: the cubic everywhere on 0-25 m/s, the
whole law beyond the planing hump (``VesselModel.x_hump``), the one place a planing hull's
resistance may fall with speed (on 2021-07-20 MARV held 3.4 m/s on 30 % and 7 m/s on 33 %).
Some parameters can be fitted per day (``per_group``): the logged boat is not the same boat every
day (load, trim, sensor zero).

Pooled over samples, the long runs decide the fit and a short run (or a whole day) can be traded
away: the day-free fit of the six 2021 runs is worse than the thesis in surge on three of them,
and was on two of three runs outside the dev set. ``worse_runs`` names the runs the fit makes
worse than the starting model; ``balance`` makes every run count the same, with a penalty on one
made worse; ``sysid_accept`` moves each group of laws only as far as held-out training days allow.
A day's calibration (``CALIBRATION``) moves only what changes, on a shipped hull.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import least_squares

from marv_autopilot.core.model import VesselModel

BOUNDS: dict[str, tuple[float, float]] = {
    "d1": (0.0, 1500.0),              # N/(m/s); the thesis has 285.7
    "d2": (-150.0, 150.0),            # N/(m/s)^2
    "d3": (0.0, 10.0),                # N/(m/s)^3
    "k_ft": (0.05, 1.5),              # jet thrust scaling
    "k_mu": (0.0, 4.0),               # surge added mass, in units of m/20
    "k_mv": (0.0, 2.0),
    "k_mr": (0.0, 4.0),
    "y0": (0.0, 3000.0),
    "y1": (0.0, 5000.0),
    "n0": (1.0, 5000.0),              # yaw damping must stay > 0 or the hull spins up at rest
    "n1": (0.0, 10000.0),
    "k_yaw": (0.1, 5.0),
    "k_sway": (0.0, 5.0),
    "x_rr": (0.0, 20000.0),
    "y_ur": (0.0, 2000.0),            # kg; the rigid body alone gives m - X_udot ~ 500
    "n_uv": (-2000.0, 2000.0),        # kg; potential flow (Munk) gives -(Y_vdot - X_udot) ~ +640
    "n_u": (0.0, 2000.0),
    "throttle_idle_pct": (0.0, 20.0),
    "steering_bias_deg": (-8.0, 8.0),  # the README's straight-running angle is +1..+4 deg
    "x_hump": (0.0, 2000.0),          # N; the cubic at 4 m/s is ~750 N
    "u_hump": (2.0, 8.0),             # m/s; volumetric Froude 1-2 for MARV's 0.47 m^3 is 2.8-5.5 m/s
    "w_hump": (0.3, 4.0),             # m/s
    "k_rev": (0.05, 1.0),             # share of the jet's momentum the bucket turns forward
    "k_rev_thr": (0.05, 1.0),         # jet throttle per % of reverse lever
    "k_yaw_rev": (-10.0, 10.0),       # either sign: the data says which way the reversed jet turns the boat
    "steering_bias_rev_deg": (-10.0, 10.0),
}
"""Physically sensible range of each fittable parameter."""

SCALES: dict[str, float] = {"d1": 100.0, "d2": 10.0, "d3": 0.5, "k_ft": 0.1, "k_mu": 0.5, "k_mv": 0.5,
                            "k_mr": 0.3, "y0": 50.0, "y1": 200.0, "n0": 100.0, "n1": 500.0,
                            "k_yaw": 0.2, "k_sway": 0.2, "x_rr": 500.0, "y_ur": 50.0, "n_uv": 50.0, "n_u": 50.0,
                            "throttle_idle_pct": 2.0, "steering_bias_deg": 1.0,
                            "x_hump": 100.0, "u_hump": 0.3, "w_hump": 0.2,
                            "k_rev": 0.05, "k_rev_thr": 0.05, "k_yaw_rev": 0.2, "steering_bias_rev_deg": 1.0}
"""Typical size of a meaningful change of each parameter (the optimiser works in these units)."""

DEFAULT_FIT: tuple[str, ...] = ("d1", "d2", "d3", "k_ft", "throttle_idle_pct", "x_rr", "n0", "n1", "n_u", "k_yaw",
                                "k_mr", "steering_bias_deg", "y0", "y1", "k_sway", "y_ur", "n_uv",
                                "x_hump", "u_hump", "w_hump")
"""Fitted unless told otherwise. Each axis has one redundant scale (thrust vs drag vs added mass
in surge, k_sway vs y0/y1 vs k_mv in sway), so the surge and sway added-mass scalings stay at the
thesis values by default. The yaw inertia (k_mr) is fitted: the logged boat answers the nozzle
at low speed a good deal slower than the thesis's I_z + 0.3 N_rdot lets it."""

REVERSE_FIT: tuple[str, ...] = ("k_rev", "k_rev_thr", "k_yaw_rev", "steering_bias_rev_deg")
"""The reverse bucket's parameters: fitted by default only from runs with the reverse lever
pulled, the one thing that moves them (``default_fit``)."""


CALIBRATION: tuple[str, ...] = ("k_ft",)
"""What a day's calibration (``marv sysid --calibrate``) fits on a shipped hull: the jet's thrust
scale, the one quantity that both changes from day to day (load, trim, the intake: 0.40-0.54 from
the first minute of each dev day) and carries to the rest of the day. Calibrated on the first
60 s of a day left out of the hull's fit (benchmarks/bench_sysid.py), the straight-running
steering angle too makes the rest of 2021-06-23 worse than the thesis in yaw rate (11.6 and 11.1
against 11.3 and 9.8 deg/s; 7.6 and 8.0 with k_ft alone); the idle share stays at its bound 0 on
every day; k_yaw, calibrated on the day's first run (13 s), takes the turning circles' yaw rate
from 3.5 to 19.6 deg/s. ``--fit`` calibrates others where a day needs it."""

BALANCE_PENALTY = 10.0
"""Weight of the never-worse penalty: a run 10 % worse than the starting model in one axis costs
as much as that run's whole error (``fit_model``'s ``balance``)."""
BALANCE_SOFTNESS = 0.05
"""Width of the penalty's knee (share of the starting error): a smooth softplus, because every run
starts exactly at the knee, where a hinge's one-sided finite differences stall the fit at once."""
SWAY_SHARE = 0.5
"""Weight of the sway ratio beside surge and yaw rate in a balanced fit: the logged sway is over
ground (current, INS heading error), a second opinion, and no run is judged by it."""


def default_fit(reversing: bool) -> tuple[str, ...]:
    """What a fit moves unless told otherwise: ``DEFAULT_FIT``, and the bucket when the runs use it."""
    return DEFAULT_FIT + REVERSE_FIT if reversing else DEFAULT_FIT


SIGMA_U = 0.5                     # m/s
SIGMA_V = 1.5                     # m/s: the logged v is over ground, with the current and the INS heading
                                  # error in it (apparent drift up to 7 deg, ~1 m/s at 9 m/s)
SIGMA_R = math.radians(3.0)       # rad/s
DRAG_CHECK_SPEEDS = np.linspace(0.5, 25.0, 50)
"""Where the drag must stay a growing resistance (MARV tops out near 16 m/s; a margin above)."""
MIN_DRAG_COEFF = 20.0
"""N/(m/s): F_d(u)/u may not fall below this anywhere on ``DRAG_CHECK_SPEEDS``."""
MIN_DRAG_SLOPE = 5.0
"""N/(m/s): the least slope dF_d/du of the cubic on 0-25 m/s and of the whole law past the hump."""
FIT_MARGIN = 2.0
"""The fit's penalty aims at this multiple of the two minima (see ``drag_penalty``)."""


@dataclass(frozen=True)
class Window:
    """A stretch of one logged run the simulator replays from its first logged state."""

    source: str
    start: int                    # first sample index in the run
    stop: int                     # one past the last
    reference: np.ndarray         # (stop - start, 6) logged north, east, psi, u, v, r
    group: str = ""               # calibration group (the day of the run) for per-group parameters


Simulator = Callable[[VesselModel, Window], np.ndarray]
"""Returns the simulated (north, east, psi, u, v, r) at the window's samples."""


@dataclass(frozen=True)
class FitResult:
    model: VesselModel            # shared parameters; per-group ones refitted as one value for all groups
    names: tuple[str, ...]
    cost_start: float             # mean squared weighted error, thesis/base parameters
    cost: float                   # the same with the fitted parameters
    nfev: int
    status: str
    per_group: tuple[str, ...] = ()
    groups: dict[str, VesselModel] = field(default_factory=dict)   # the model of each group


def make_windows(source: str, state: np.ndarray, ts: float, length_s: float = 15.0,
                 min_length_s: float = 5.0, group: str = "") -> list[Window]:
    """Cut a run's logged states into back-to-back windows with a complete state throughout.

    A gap in the log ends a window; a remainder shorter than ``min_length_s`` is dropped
    (too short to show anything but the start-up transient).
    """
    if not (length_s > 0 and ts > 0 and min_length_s >= 0):
        raise ValueError(f"window length and sample period must be > 0, got {length_s!r}, {ts!r}")
    state = np.asarray(state, float)
    if state.ndim != 2 or state.shape[1] != 6:
        raise ValueError(f"{source}: expected an (n, 6) state array, got shape {state.shape}")
    n_win, n_min = max(2, round(length_s / ts) + 1), max(2, round(min_length_s / ts) + 1)
    finite = np.isfinite(state).all(axis=1)
    out: list[Window] = []
    i, n = 0, len(state)
    while i < n:
        if not finite[i]:
            i += 1
            continue
        j = i + 1
        while j < n and j - i < n_win and finite[j]:
            j += 1
        if j - i >= n_min:
            out.append(Window(source, i, j, state[i:j], group))
        i = j
    return out


def day_of(unix_time: np.ndarray) -> str:
    """The UTC date (YYYY-MM-DD) a run was logged on, from its clock column; "" when unknown."""
    finite = np.asarray(unix_time, float)
    finite = finite[np.isfinite(finite)]
    if not len(finite):
        return ""
    return time.strftime("%Y-%m-%d", time.gmtime(float(finite[0])))


def whole_run(source: str, state: np.ndarray, start: int, group: str = "") -> Window:
    """The open-loop window ``marv replay`` scores: from the logged state at ``start`` to the end.

    Unlike ``make_windows`` the reference may have gaps (NaN rows): the simulation runs through
    them on the held inputs and those samples are simply not scored, as in the replay's RMS.
    """
    state = np.asarray(state, float)
    if state.ndim != 2 or state.shape[1] != 6:
        raise ValueError(f"{source}: expected an (n, 6) state array, got shape {state.shape}")
    if not (0 <= start < len(state) - 1 and np.isfinite(state[start]).all()):
        raise ValueError(f"{source}: an open-loop run needs a complete logged state at its start")
    return Window(source, start, len(state), state[start:], group)


def _weighted_errors(model: VesselModel, window: Window, simulate: Simulator) -> np.ndarray:
    sim = simulate(model, window)
    ref = window.reference
    e = np.concatenate([(sim[1:, 3] - ref[1:, 3]) / SIGMA_U,
                        (sim[1:, 4] - ref[1:, 4]) / SIGMA_V,
                        (sim[1:, 5] - ref[1:, 5]) / SIGMA_R])
    logged = np.isfinite(np.concatenate([ref[1:, 3], ref[1:, 4], ref[1:, 5]]))
    e = np.where(np.isfinite(e), e, 1e3)     # a run-away simulation is a large error, not a crash
    return np.where(logged, e, 0.0)          # a gap in the log is not scored


def drag_penalty(model: VesselModel, margin: float = 1.0) -> np.ndarray:
    """How far the drag falls short of a growing resistance on ``DRAG_CHECK_SPEEDS`` (0 when fine).

    ``margin`` scales the minima; the fit aims at ``FIT_MARGIN`` times them so that its optimum,
    which may lean on the penalty a little, still passes the check at 1.

    Three checks per speed: F_d(u)/u >= ``MIN_DRAG_COEFF``; the cubic's slope d1 + 2 d2 u + 3 d3 u^2
    >= ``MIN_DRAG_SLOPE`` (a cubic that turns down, as an unconstrained fit's d2 < 0, d3 ~ 0 does
    above ~12 m/s, would let the simulated boat run away at full throttle); and the same least
    slope for the whole law beyond u_hump + 2 w_hump, where the hump has faded out.
    """
    u = DRAG_CHECK_SPEEDS
    drag = np.array([model.surge_drag(x) for x in u])
    coeff = drag / u
    cubic_slope = model.d1 + 2.0 * model.d2 * u + 3.0 * model.d3 * u * u
    du = 1e-3
    slope = (np.array([model.surge_drag(x + du) for x in u]) - drag) / du
    past_hump = u >= model.u_hump + 2.0 * model.w_hump if model.x_hump else np.ones_like(u, bool)
    least_coeff, least_slope = MIN_DRAG_COEFF * margin, MIN_DRAG_SLOPE * margin
    return np.concatenate([np.maximum(0.0, least_coeff - coeff) / 10.0,
                           np.maximum(0.0, least_slope - cubic_slope) / 10.0,
                           np.where(past_hump, np.maximum(0.0, least_slope - slope), 0.0) / 10.0])


def physical_problems(model: VesselModel) -> list[str]:
    """What makes ``model`` unphysical (empty when it is fine)."""
    problems = []
    n = len(DRAG_CHECK_SPEEDS)
    short = drag_penalty(model)
    if short[:n].max() > 0.0:
        problems.append(f"surge drag F_d(u)/u falls below {MIN_DRAG_COEFF:g} N s/m somewhere in 0.5-25 m/s")
    if short[n:].max() > 0.0:
        problems.append(f"surge drag grows by less than {MIN_DRAG_SLOPE:g} N per m/s somewhere in 0.5-25 m/s "
                        "(the cubic anywhere, the whole law past the planing hump)")
    for name, (lo, hi) in BOUNDS.items():
        if name in REVERSE_FIT and not model.k_rev:
            continue                            # no bucket modelled: its parameters do nothing
        value = getattr(model, name)
        if not (lo <= value <= hi):
            problems.append(f"{name} = {value:g} outside [{lo:g}, {hi:g}]")
    if not (model.m_u > 0 and model.m_v > 0 and model.I_r > 0):
        problems.append("effective masses must be positive")
    return problems


def check_names(names: Sequence[str]) -> tuple[str, ...]:
    """The fit's parameter names, checked against the model and the bounds table."""
    known = {f.name for f in fields(VesselModel)}
    names = tuple(dict.fromkeys(n.strip() for n in names if n.strip()))
    if not names:
        raise ValueError("nothing to fit: give at least one parameter")
    for n in names:
        if n not in known:
            raise ValueError(f"{n!r} is not a model parameter")
        if n not in BOUNDS:
            raise ValueError(f"{n!r} is not fittable (fittable: {', '.join(BOUNDS)})")
    return names


def _axes(model: VesselModel, window: Window, simulate: Simulator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The weighted errors in u, v and r of ``model`` on ``window`` (0 where the log has a gap)."""
    return tuple(np.split(_weighted_errors(model, window, simulate), 3))


class _Balance:
    """Each run's error in each axis as a ratio to the starting model's, and the never-worse penalty
    (``BALANCE_PENALTY`` times a softplus of the ratio less 1, ``BALANCE_SOFTNESS`` wide).

    All windows of one run (``Window.source``) are pooled, so that a run cut into restarted
    windows counts as much as one replayed whole. A run the starting model fits exactly (a
    synthetic one) is measured against a floor of 1 % of the weighted units instead.
    """

    def __init__(self, base: VesselModel, windows: Sequence[Window], simulate: Simulator) -> None:
        self.sources = sorted({w.source for w in windows})
        sq = {src: np.zeros(3) for src in self.sources}
        for w in windows:
            sq[w.source] += [float(np.sum(e * e)) for e in _axes(base, w, simulate)]
        self.weight = {src: 1.0 / np.sqrt(np.maximum(v, 1e-4)) for src, v in sq.items()}
        self.share = np.array([1.0, SWAY_SHARE, 1.0]) / math.sqrt(len(self.sources))

    def residuals(self, models_of: Callable[[Window], VesselModel], windows: Sequence[Window],
                  simulate: Simulator) -> np.ndarray:
        parts, sq = [], {src: np.zeros(3) for src in self.sources}
        for w in windows:
            scaled = [e * k for e, k in zip(_axes(models_of(w), w, simulate), self.weight[w.source] * self.share)]
            sq[w.source] += [float(np.sum(e * e)) for e in scaled]
            parts += scaled
        ratio = {src: np.sqrt(v) / self.share for src, v in sq.items()}   # 1 = as good as the start
        worse = [BALANCE_PENALTY * BALANCE_SOFTNESS * np.logaddexp(0.0, (ratio[src][k] - 1.0) / BALANCE_SOFTNESS)
                 * self.share[k] for src in self.sources for k in (0, 2)]
        return np.concatenate(parts + [np.array(worse)])


def run_rms(model_of: Callable[[Window], VesselModel], windows: Sequence[Window],
            simulate: Simulator) -> dict[tuple[str, str], np.ndarray]:
    """Each run's (source, group) rms error over its windows: surge (m/s) and yaw rate (deg/s)."""
    sq: dict[tuple[str, str], np.ndarray] = {}
    n: dict[tuple[str, str], int] = {}
    for w in windows:
        e_u, _, e_r = _axes(model_of(w), w, simulate)
        key = (w.source, w.group)
        sq[key] = sq.get(key, np.zeros(2)) + [float(e_u @ e_u), float(e_r @ e_r)]
        n[key] = n.get(key, 0) + int(np.isfinite(w.reference[1:, 3]).sum())
    return {key: np.sqrt(v / max(n[key], 1)) * [SIGMA_U, math.degrees(SIGMA_R)] for key, v in sq.items()}


SAME_RMS = np.array([0.002, 0.02])
"""m/s, deg/s: a smaller change of a run's rms is none (a run the start fits all but exactly)."""


def worse_than(before: dict[tuple[str, str], np.ndarray], after: dict[tuple[str, str], np.ndarray],
               tolerance: float = 0.01) -> list[tuple[str, str, str, float, float]]:
    """Where the ``run_rms`` ``after`` exceed ``before`` by more than ``tolerance`` (relative) and
    ``SAME_RMS``: (source, group, axis "u" or "r", before, after)."""
    return [(source, group, axis, float(b[k]), float(after[source, group][k]))
            for (source, group), b in before.items() for k, axis in enumerate("ur")
            if after[source, group][k] > b[k] + max(b[k] * tolerance, SAME_RMS[k])]


def worse_runs(base: VesselModel, fitted: Callable[[Window], VesselModel], windows: Sequence[Window],
               simulate: Simulator, tolerance: float = 0.01) -> list[tuple[str, str, str, float, float]]:
    """Runs on which the fit is worse than ``base`` (``worse_than`` of their ``run_rms``)."""
    return worse_than(run_rms(lambda w: base, windows, simulate), run_rms(fitted, windows, simulate), tolerance)


def fit_model(base: VesselModel, windows: Sequence[Window], simulate: Simulator,
              names: Sequence[str] = DEFAULT_FIT, max_nfev: int = 400,
              progress: Callable[[int], None] | None = None, per_group: Sequence[str] = (),
              balance: VesselModel | None = None) -> FitResult:
    """Least-squares fit of ``names`` starting from ``base``; the rest of ``base`` is kept.

    ``balance`` (a model, usually ``base``) weights every run the same, as its error relative to
    that model's, and penalises any run made worse than it in surge or yaw rate (``_Balance``);
    otherwise every logged sample counts the same. The costs are then mean squared ratios (about
    2.25 where every run is as good as ``balance``, more when one is worse). The balanced cost is
    steep (a short run with a small error weighs as much as a long one), so without per-group
    names half of ``max_nfev`` first fits by sample, which finds the basin, and the balanced fit
    starts from there.

    ``per_group`` names (a subset of ``names``) get one value per window group (the day of the
    run): the calibration of that day's installation and load, while the hull is shared. The
    boat is not the same boat every day: at 34 % throttle it planed at 7 m/s on 2021-07-20
    and held 5 m/s at 37.5 % on 2021-09-23, which no one set of parameters reproduces.

    The returned ``model`` is the day-free one: the shared hull with the per-group names fitted
    again as one value for all windows (a sample-weighted mean of the days' values can be far
    off when one day is unlike the others: k_ft 0.41, 0.59 and 0.44 on the three 2021 days).

    ``progress(n)`` is called after each simulated evaluation of all windows (n so far), so
    the caller can show a bar; the Jacobian is by finite differences, one evaluation per
    parameter. ``max_nfev`` bounds every evaluation, those of the Jacobian and of the per-group
    refit included (SciPy's own ``max_nfev`` leaves the Jacobian's out): when it is spent, the
    best parameters evaluated so far are the result.
    """
    names = check_names(names)
    if balance is None or per_group or max_nfev < 2:
        return _fit(base, windows, simulate, names, max_nfev, progress, per_group, balance)
    first = _fit(base, windows, simulate, names, max_nfev // 2, progress)
    done = first.nfev
    then = _fit(first.model, windows, simulate, names, max_nfev - done,
                None if progress is None else lambda n: progress(done + n), balance=balance)
    return FitResult(then.model, names, then.cost_start, then.cost, done + then.nfev,
                     f"{then.status} (after {done} evaluations weighted by sample)")


def _fit(base: VesselModel, windows: Sequence[Window], simulate: Simulator, names: tuple[str, ...],
         max_nfev: int, progress: Callable[[int], None] | None, per_group: Sequence[str] = (),
         balance: VesselModel | None = None) -> FitResult:
    """``fit_model`` in one stage."""
    local = tuple(n for n in names if n in set(per_group))
    if len(local) != len(tuple(dict.fromkeys(per_group))):
        raise ValueError("per-group parameters must be among the fitted ones")
    if not windows:
        raise ValueError("no usable window in the data (need runs with a complete logged state)")
    shared = tuple(n for n in names if n not in local)
    groups = sorted({w.group for w in windows}) if local else [""]
    slots = [(n, None) for n in shared] + [(n, g) for g in groups for n in local]
    lo = np.array([BOUNDS[n][0] for n, _ in slots])
    hi = np.array([BOUNDS[n][1] for n, _ in slots])
    scale = np.array([SCALES[n] for n, _ in slots])
    x0 = np.clip(np.array([float(getattr(base, n)) for n, _ in slots]), lo, hi)
    n_samples = sum(int(np.isfinite(w.reference[1:, 3:]).sum()) for w in windows)
    norm = 1.0 / math.sqrt(n_samples)
    count = 0
    budget = max_nfev if not local else max(1, max_nfev * 3 // 4)   # the rest for the day-free refit
    best: list = [math.inf, x0, None]   # cost, parameters, residuals of the best evaluation

    def models_at(x: np.ndarray) -> dict[str, VesselModel]:
        common = {n: float(v) for (n, g), v in zip(slots, x) if g is None}
        return {grp: base.with_(**common, **{n: float(v) for (n, g), v in zip(slots, x) if g == grp})
                for grp in groups}

    balanced = _Balance(balance, windows, simulate) if balance is not None else None

    def model_of(models: dict[str, VesselModel], w: Window) -> VesselModel:
        return models[w.group] if local else models[""]

    def residuals(x: np.ndarray) -> np.ndarray:
        nonlocal count
        if count >= budget:
            raise _EvaluationsSpent
        models = models_at(x)
        if balanced is not None:
            e = balanced.residuals(lambda w: model_of(models, w), windows, simulate)
        else:
            e = np.concatenate([_weighted_errors(model_of(models, w), w, simulate) for w in windows]) * norm
        count += 1
        if progress is not None:
            progress(count)
        r = np.concatenate([e] + [drag_penalty(m, FIT_MARGIN) for m in models.values()])
        cost = float(np.sum(r ** 2))
        if cost < best[0]:
            best[:] = cost, np.array(x, dtype=float), r
        return r

    r0 = residuals(x0)
    try:
        # xtol compares the raw step with the raw parameters (n1 ~ 1500 next to k_ft ~ 0.4): a balanced fit
        # takes its first steps in the small ones, which 1e-4 would take for convergence
        sol = least_squares(residuals, x0, bounds=(lo, hi), x_scale=scale, diff_step=1e-3,
                            method="trf", max_nfev=budget, xtol=1e-4 if balanced is None else 1e-9, ftol=1e-5)
        x, fun, message = sol.x, sol.fun, sol.message
    except _EvaluationsSpent:
        share = "" if budget == max_nfev else f" (the per-day stage's share of --max-evals {max_nfev})"
        x, fun, message = best[1], best[2], f"the limit of {budget} evaluations was reached{share}"
    fitted = models_at(x)
    n_err = len(r0) - len(drag_penalty(base)) * len(fitted)
    if not local:
        return FitResult(fitted[""], names, float(np.sum(r0[:n_err] ** 2)), float(np.sum(fun[:n_err] ** 2)),
                         count, message)
    # the day-free model: the shared hull with the one calibration that fits every day best (a
    # mean of the days' values can be far off when one day is unlike the others)
    weight = {g: sum(int(np.isfinite(w.reference[1:, 3:]).sum()) for w in windows if w.group == g) for g in groups}
    mean = {n: sum(weight[g] * getattr(fitted[g], n) for g in groups) / n_samples for n in local}
    start = fitted[groups[0]].with_(**mean)
    if max_nfev - count < 1:   # no evaluation left to refit: the weighted mean it would start from
        return FitResult(start, names, float(np.sum(r0[:n_err] ** 2)), float(np.sum(fun[:n_err] ** 2)),
                         count, message, local, fitted)
    common = fit_model(start, windows, simulate, local, max_nfev=max_nfev - count,
                       progress=None if progress is None else lambda n: progress(count + n), balance=balance)
    return FitResult(common.model, names, float(np.sum(r0[:n_err] ** 2)), float(np.sum(fun[:n_err] ** 2)),
                     count + common.nfev, message, local, fitted)


class _EvaluationsSpent(Exception):
    """Raised inside the residuals to stop SciPy at the evaluation limit."""


def with_design_constants(model: VesselModel, reference: VesselModel) -> VesselModel:
    """``model`` with the linear design constants the controller synthesis reads re-derived
    from its fitted force laws, the way ``reference`` (the thesis set) relates to its own.

    The synthesis linearises with X_u_lin, N_r_lin, F_k and F_ss rather than the nonlinear
    laws; left at the thesis values they would ignore the fit. Each is the reference value
    scaled by the change of what it linearises: X_u_lin by the slope of a fit through the origin
    of the drag on [0, u_ss] (that fit alone gives the thesis's -146.4 to 1 %), N_r_lin by that
    of the yaw damping at u_ss on [0, 0.6] rad/s, F_k by that of the jet thrust over the
    throttle range, F_ss by the yaw moment k_yaw F_d(u_ss) that holds u_ss.
    """
    u = np.linspace(0.0, model.u_ss, 101)
    r = np.linspace(0.0, 0.6, 101)

    def slope(x: np.ndarray, y: np.ndarray) -> float:
        return float(x @ y / (x @ x))

    def drag_slope(m: VesselModel) -> float:
        return slope(u, np.array([m.surge_drag(x) for x in u]))

    def thrust_slope(m: VesselModel) -> float:
        throttle = np.linspace(0.0, 100.0, 101)
        return slope(throttle, np.array([m.thrust(x, 0.0) for x in throttle]))

    def yaw_moment(m: VesselModel) -> float:
        return m.k_yaw * m.surge_drag(m.u_ss)

    return model.with_(
        X_u_lin=reference.X_u_lin * drag_slope(model) / drag_slope(reference),
        N_r_lin=-slope(r, np.array([model.yaw_damping(x, model.u_ss) for x in r]))
        * reference.N_r_lin / -slope(r, np.array([reference.yaw_damping(x, reference.u_ss) for x in r])),
        F_k=reference.F_k * thrust_slope(model) / thrust_slope(reference),
        F_ss=reference.F_ss * yaw_moment(model) / yaw_moment(reference),
    )
