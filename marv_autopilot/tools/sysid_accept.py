"""A fit that never makes a day worse: each group of laws moves from the starting model only as far
toward the fit as the training days, each left out of it in turn, allow (``fit_shrunk``, ``marv
sysid``'s default), or all the way only if every one accepts it (``fit_by_day``, ``--acceptance
by-day``). Why and how, with the dev days' figures: docs/sysid.md.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass

import numpy as np

from marv_autopilot.core.model import VesselModel
from marv_autopilot.tools.sysid import (REVERSE_FIT, FitResult, Simulator, Window, fit_model, run_rms, worse_runs,
                                        worse_than)
from marv_autopilot.tools.sysid_checks import directional_problem


@dataclass(frozen=True)
class Group:
    """Laws accepted or refused together, and the axes (``"u"`` surge, ``"r"`` yaw rate) that judge them."""

    name: str
    names: frozenset[str]
    axes: tuple[str, ...]


GROUPS: tuple[Group, ...] = (
    Group("surge", frozenset({"d1", "d2", "d3", "k_ft", "throttle_idle_pct", "x_rr", "x_hump", "u_hump", "w_hump",
                              "k_mu"}), ("u",)),
    Group("yaw and sway", frozenset({"n0", "n1", "n_u", "k_yaw", "k_mr", "steering_bias_deg", "y0", "y1", "k_sway",
                                     "y_ur", "n_uv", "k_mv"}), ("r",)),
    Group("reverse bucket", frozenset(REVERSE_FIT), ("u", "r")),
)
"""The model's laws by what they drive: the surge equation (drag, hump, jet, turn drag) is judged
on surge, the steering, yaw and sway laws (the sway feeds the yaw through the Munk moment) on yaw
rate, and the bucket on both, on the runs that pull the reverse lever."""
YAW, BUCKET = GROUPS[1], GROUPS[2]
"""The laws of the sway-yaw dynamics, which the directional-stability check judges (``Unstable``),
and the bucket, which only runs that pull the reverse lever can judge."""


AXES = {"u": ("surge", "m/s"), "r": ("yaw rate", "deg/s")}
"""A run's error axes (``run_rms``, ``worse_than``): the name a warning gives each, and its unit."""


def run_name(source: str) -> str:
    """The log a window source names (``marv sysid`` keys them "name#index")."""
    return source.rpartition("#")[0] or source


@dataclass(frozen=True)
class Refusal:
    """A group a held-out day refused: fitted without ``day``, it made ``source`` worse in ``axis``."""

    group: str
    day: str
    source: str
    axis: str                 # "u" (m/s) or "r" (deg/s)
    before: float             # the starting model's rms on the run
    after: float              # the fit's: without the day (held out), or with it (in-sample)
    held_out: bool = True     # False: fitted on every day, the group trades this run for the others

    def warning(self) -> str:
        """The warning ``marv sysid`` prints."""
        axis, unit = AXES[self.axis]
        traded = "" if self.held_out else ", traded for the others"
        return (f"{self.group} laws refused by {self.day}: fitted "
                f"{'without that day' if self.held_out else 'on every day'} they make "
                f"{run_name(self.source)} worse in {axis} "
                f"({self.before:.2f} -> {self.after:.2f} {unit} rms{traded}): "
                "the model's structure cannot fit that day with the others; kept at the starting model")

    def record(self) -> str:
        """The refusal in a model file's ``about: fit: refused``."""
        return (f"{self.group}: {self.day} {run_name(self.source)} {self.axis} {self.before:.3g} -> "
                f"{self.after:.3g} {'held out' if self.held_out else 'in-sample'}")


@dataclass(frozen=True)
class Unstable:
    """A group refused because, fitted (without ``day``, or on every day when ``day`` is ""), it makes
    straight running unstable in sway and yaw from ``speed`` up, where the starting model is stable."""

    group: str
    day: str
    speed: float              # m/s: the lowest unstable speed found
    top: float                # m/s: the fitted model's top speed, the envelope checked
    held_out: bool = True

    def warning(self) -> str:
        """The warning ``marv sysid`` prints."""
        fitted = f"fitted without {self.day}" if self.held_out else "fitted on every day"
        return (f"{self.group} laws refused: {fitted} they make straight running unstable in sway and yaw "
                f"from {self.speed:.1f} m/s (checked up to the top speed, {self.top:.1f} m/s): a yaw rate that "
                "grows with the nozzle centred, at a speed no training run may have reached; kept at the "
                "starting model")

    def record(self) -> str:
        """The refusal in a model file's ``about: fit: refused``."""
        return (f"{self.group}: {self.day or 'every day'} unstable from {self.speed:.3g} m/s "
                f"{'held out' if self.held_out else 'in-sample'}")


@dataclass(frozen=True)
class AcceptedFit:
    result: FitResult         # the accepted groups fitted on every training day (the base when none is)
    accepted: tuple[str, ...]     # group names fitted
    refusals: tuple[Refusal | Unstable, ...]
    untested: tuple[str, ...]     # group names fitted that no held-out day could judge
    nfev: int                 # every evaluation, the held-out days' fits included


def group_of(name: str) -> Group:
    """The group a fittable parameter belongs to."""
    return next(g for g in GROUPS if name in g.names)


def fit_by_day(base: VesselModel, windows: Sequence[Window], simulate: Simulator, names: Sequence[str],
               max_nfev: int = 400, reversing: Collection[str] = (),
               progress: Callable[[int], None] | None = None,
               fit: Callable[..., FitResult] = fit_model) -> AcceptedFit:
    """Fit ``names`` from ``base`` on ``windows``, moving only the groups every held-out day accepts
    and that, fitted on every day, leave no training run worse in their axes (no run traded away).

    The days are the windows' groups (``Window.group``); ``reversing`` names the sources (runs)
    that use the reverse lever, the only ones that test the bucket. Each held-out day's fit gets
    a third of ``max_nfev`` (it has less data and only decides), the final fit all of it. ``fit``
    is ``sysid.fit_model`` or the same with other options (weighting, per-day parameters).
    """
    days = sorted({w.group for w in windows})
    active = list(dict.fromkeys(names))
    refusals: list[Refusal | Unstable] = []
    tested: set[str] = set()
    spent = 0

    def counted(n: int) -> None:
        if progress is not None:
            progress(spent + n)

    def judged(fitted: Sequence[str], scored: Sequence[Window]) -> list[Group]:
        """The groups of ``fitted`` that ``scored`` can judge (the bucket only where the lever is pulled)."""
        return [g for g in GROUPS if g.names & set(fitted)
                and (g is not BUCKET or any(w.source in reversing for w in scored))]

    def judge(model: VesselModel, fitted: Sequence[str], scored: Sequence[Window], day: str,
              held_out: bool) -> list[Refusal | Unstable]:
        """The refusals of the groups of ``fitted`` that ``model`` makes worse on ``scored`` or unstable."""
        worse = worse_runs(base, lambda w: model, scored, simulate)
        found: list[Refusal | Unstable] = [
            Refusal(g.name, day or grp, source, axis, before, after, held_out)
            for g in judged(fitted, scored) for source, grp, axis, before, after in worse if axis in g.axes]
        unstable = directional_problem(model, base) if YAW.names & set(fitted) else None
        if unstable is not None:
            found.append(Unstable(YAW.name, day, *unstable, held_out))
        return found

    while True:
        found: list[Refusal | Unstable] = []
        for day in days if len(days) > 1 else ():
            held = [w for w in windows if w.group == day]
            train = [w for w in windows if w.group != day]
            inner = [n for n in active if n not in REVERSE_FIT or any(w.source in reversing for w in train)]
            if not inner:
                continue
            result = fit(base, train, simulate, inner, max_nfev=max(1, max_nfev // 3), progress=counted)
            spent += result.nfev
            found += judge(result.model, inner, held, day, True)
            tested.update(g.name for g in judged(inner, held))
        if not found:
            final = fit(base, windows, simulate, active, max_nfev=max_nfev, progress=counted)
            spent += final.nfev
            found = judge(final.model, active, windows, "", False)
            if not found:
                break
        first = next(g.name for g in GROUPS if any(r.group == g.name for r in found))
        refusals += [r for r in found if r.group == first]
        active = [n for n in active if group_of(n).name != first]
        if not active:
            final = FitResult(base, (), 0.0, 0.0, 0, "every group refused: the starting model kept")
            break
    accepted = tuple(dict.fromkeys(group_of(n).name for n in active))
    return AcceptedFit(final, accepted, tuple(refusals), tuple(g for g in accepted if g not in tested), spent)


STEPS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
"""The shares of the way from the starting model to the fit a group of laws may move (``fit_shrunk``)."""


@dataclass(frozen=True)
class Limit:
    """Why a group stopped at ``step`` of the way to the fit: one step further, the fit without ``day``
    (held out) or on every day (``day`` "", in-sample) makes ``source`` worse in ``axis``, or (``axis``
    "stability") turns straight running unstable from ``after`` m/s; or (``axis`` "best") the held-out
    days replay best at ``step``."""

    group: str
    step: float
    day: str
    source: str
    axis: str                 # "u" (m/s), "r" (deg/s), "stability" or "best"
    before: float             # the starting model's rms on the run (0 for "stability")
    after: float              # at the next step

    def warning(self) -> str:
        """The warning ``marv sysid`` prints."""
        run = run_name(self.source)
        head = f"{self.group} laws moved {self.step:.0%} of the way from the starting model to the fit: "
        fitted = f"fitted without {self.day}" if self.day else "fitted on every day"
        if self.axis == "stability":
            return head + (f"{fitted}, a step further makes straight running unstable in sway and yaw from "
                           f"{self.after:.1f} m/s")
        if self.axis == "best":
            return head + "the training days, each held out of the fit in turn, replay best there"
        axis, unit = AXES[self.axis]
        what = "held out" if self.day else "traded for the others: the model's structure cannot fit it with them"
        return head + (f"{fitted}, a step further makes {run} worse in "
                       f"{axis} ({self.before:.2f} -> {self.after:.2f} "
                       f"{unit} rms, {what})")

    def record(self) -> str:
        """The limit in a model file's ``about: fit: limited``."""
        where = self.day or "in-sample"
        if self.axis == "stability":
            return f"{self.group} {self.step:g}: {where} unstable from {self.after:.3g} m/s"
        if self.axis == "best":
            return f"{self.group} {self.step:g}: held-out days best"
        return (f"{self.group} {self.step:g}: {where} {run_name(self.source)} {self.axis} "
                f"{self.before:.3g} -> {self.after:.3g}")


@dataclass(frozen=True)
class ShrunkFit:
    """What ``fit_shrunk`` returns: the written fit, the raw one, and how far each group moved and why."""

    result: FitResult         # the fit on every training day, each group moved ``steps`` of the way
    raw: FitResult            # that fit before the steps (``--acceptance none``)
    steps: dict[str, float]   # group name -> share of the way from the starting model to the fit
    limits: tuple[Limit, ...]
    untested: tuple[str, ...]     # groups moved that no held-out day could judge
    nfev: int                 # every fit's evaluations, the held-out days' included


def blend(base: VesselModel, fitted: VesselModel, steps: dict[str, float]) -> VesselModel:
    """``base`` with each group of ``steps`` moved that share of the way to ``fitted``."""
    return base.with_(**{n: getattr(base, n) + share * (getattr(fitted, n) - getattr(base, n))
                         for g in GROUPS if (share := steps.get(g.name, 0.0)) for n in g.names})


def fit_shrunk(base: VesselModel, windows: Sequence[Window], simulate: Simulator, names: Sequence[str],
               max_nfev: int = 400, reversing: Collection[str] = (),
               progress: Callable[[int], None] | None = None,
               fit: Callable[..., FitResult] = fit_model) -> ShrunkFit:
    """Fit ``names`` from ``base`` on ``windows`` and move each group of laws only part of the way
    (``STEPS``): as far as no training day, held out of the same fit in turn, is made worse by it
    in surge or yaw rate (a run of it, by more than 1 %), and the fit on every day leaves no
    training run worse (none traded for the others) nor straight running unstable where ``base``
    is stable. Of the steps so allowed, the one whose held-out days replay best; ties, the
    largest. ``base`` itself is always allowed, so the result is never worse on a training day.

    The days are the windows' groups; ``reversing`` names the runs that use the reverse lever, the
    only ones that judge the bucket. Each held-out day's fit gets a third of ``max_nfev``.
    """
    days = sorted({w.group for w in windows})
    fitted_groups = [g for g in GROUPS if g.names & set(names)]
    spent = 0

    def counted(n: int) -> None:
        if progress is not None:
            progress(spent + n)

    # per held-out day: the groups it judges, and at each of their steps the runs made worse
    verdicts: list[tuple[str, list[Group], dict[tuple[float, ...], tuple[list, float]]]] = []
    for day in days if len(days) > 1 else ():
        held = [w for w in windows if w.group == day]
        train = [w for w in windows if w.group != day]
        inner = [n for n in names if n not in REVERSE_FIT or any(w.source in reversing for w in train)]
        result = fit(base, train, simulate, inner, max_nfev=max(1, max_nfev // 3), progress=counted)
        spent += result.nfev
        judged = [g for g in fitted_groups if g.names & set(inner)
                  and (g is not BUCKET or any(w.source in reversing for w in held))]
        start = run_rms(lambda w: base, held, simulate)
        scored = {}
        for combo in itertools.product(STEPS, repeat=len(judged)):
            model = blend(base, result.model, {g.name: s for g, s in zip(judged, combo)})
            rms = run_rms(lambda w: model, held, simulate)
            gain = sum(float(np.log(start[k] / rms[k]).sum()) for k in start if np.all(start[k] > 0))
            scored[combo] = worse_than(start, rms), gain
        verdicts.append((day, judged, scored))

    def project(steps: dict[str, float], judged: list[Group]) -> tuple[float, ...]:
        return tuple(steps[g.name] for g in judged)

    candidates = [dict(zip((g.name for g in fitted_groups), combo))
                  for combo in itertools.product(STEPS, repeat=len(fitted_groups))]
    safe = [c for c in candidates if not any(scored[project(c, judged)][0] for _, judged, scored in verdicts)]
    safe.sort(key=lambda c: (-sum(scored[project(c, judged)][1] for _, judged, scored in verdicts),
                             -sum(c.values())))
    raw = fit(base, windows, simulate, list(names), max_nfev=max_nfev, progress=counted)
    spent += raw.nfev
    start = run_rms(lambda w: base, windows, simulate)

    def shrunk(steps: dict[str, float]) -> FitResult:
        groups = {day: blend(base, m, steps) for day, m in raw.groups.items()}
        return FitResult(blend(base, raw.model, steps), raw.names, raw.cost_start, raw.cost, raw.nfev,
                         raw.status, raw.per_group, groups)

    def trade(steps: dict[str, float]) -> tuple[str, str, float, float] | None:
        """The first training run (or "stability") the shrunk fit on every day makes worse, if any."""
        result = shrunk(steps)
        worse = worse_than(start, run_rms(lambda w: result.groups.get(w.group, result.model), windows, simulate))
        if worse:
            source, _, axis, before, after = worse[0]
            return source, axis, before, after
        if YAW.name in steps:
            for m in (result.model, *result.groups.values()):
                problem = directional_problem(m, base)
                if problem is not None:
                    return "", "stability", 0.0, problem[0]
        return None

    traded: dict[tuple[float, ...], tuple[str, str, float, float] | None] = {}
    chosen = next(c for c in safe if traded.setdefault(tuple(c.values()), trade(c)) is None)
    limits: list[Limit] = []
    for g in fitted_groups:
        step = chosen[g.name]
        if step == STEPS[-1]:
            continue
        further = {**chosen, g.name: STEPS[STEPS.index(step) + 1]}
        found = [Limit(g.name, step, day, source, axis, before, after)
                 for day, judged, scored in verdicts if g in judged
                 for source, _, axis, before, after in scored[project(further, judged)][0][:1]]
        if traded.get(tuple(further.values())) is not None:
            found.append(Limit(g.name, step, "", *traded[tuple(further.values())]))
        limits += found or [Limit(g.name, step, "", "", "best", 0.0, 0.0)]
    tested = {g.name for _, judged, _ in verdicts for g in judged}
    untested = tuple(g.name for g in fitted_groups if chosen[g.name] and g.name not in tested)
    return ShrunkFit(shrunk(chosen), raw, chosen, tuple(limits), untested, spent)
