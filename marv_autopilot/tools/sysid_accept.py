"""A fit that never makes a day worse: each group of laws is accepted by leaving training days out
(``marv sysid --acceptance by-day``). Why and how, with the dev days' figures: docs/sysid.md.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass

from marv_autopilot.core.model import VesselModel
from marv_autopilot.tools.sysid import REVERSE_FIT, FitResult, Simulator, Window, fit_model, worse_runs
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
        unit = "m/s" if self.axis == "u" else "deg/s"
        traded = "" if self.held_out else ", traded for the others"
        return (f"{self.group} laws refused by {self.day}: fitted "
                f"{'without that day' if self.held_out else 'on every day'} they make "
                f"{self.source.rpartition('#')[0]} worse in {'surge' if self.axis == 'u' else 'yaw rate'} "
                f"({self.before:.2f} -> {self.after:.2f} {unit} rms{traded}): "
                "the model's structure cannot fit that day with the others; kept at the starting model")

    def record(self) -> str:
        """The refusal in a model file's ``about: fit: refused``."""
        return (f"{self.group}: {self.day} {self.source.rpartition('#')[0]} {self.axis} {self.before:.3g} -> "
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
