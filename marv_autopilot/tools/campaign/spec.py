"""The campaign spec: which factors a campaign varies, read from YAML and checked up front.

A spec is checked before a single run is submitted, so that a typo costs a second and not a
night of cluster time; every error names the file, the key and what is wrong with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from marv_autopilot.core.params import definition

GUIDANCE_LAWS = {"pure_pursuit": 0, "los": 1, "ilos": 2}   # MARV_GUIDANCE values by name
GUIDANCE_NAMES = {v: k for k, v in GUIDANCE_LAWS.items()}
DISTRIBUTIONS = ("uniform", "normal", "choice")
# each disturbance of a sea state: its components in the order `marv sitl` takes them
DISTURBANCES = {
    "current": ("speed", "toward_deg"),
    "wind": ("speed", "from_deg"),
    "waves": ("hs", "period", "from_deg"),
}
BUILTIN_MODEL = "thesis"
_TOP_KEYS = {"name", "missions", "models", "guidance", "params", "sea_states", "seeds", "seed",
             "time_limit_s", "duration_s", "lead"}
# a lead's options (``marv sitl --lead-*``) as a spec names them -> SitlOptions field, and the range allowed
LEAD_OPTIONS = {"speed": ("lead_speed", 0.1, 15.0), "rate_hz": ("lead_rate", 0.1, 50.0),
                "latency_s": ("lead_latency", 0.0, 10.0), "loss": ("lead_loss", 0.0, 0.99),
                "noise_m": ("lead_noise", 0.0, 100.0)}
_LEAD_KEYS = {"missions", "warmup_s", *LEAD_OPTIONS}


class CampaignSpecError(ValueError):
    """The spec cannot be run; the message is ``file: key: what is wrong``."""


@dataclass(frozen=True)
class Distribution:
    """A random factor: drawn per run from the run's seed, so a run id fixes its value."""

    kind: str
    args: tuple[float, ...]


Value = float | Distribution


@dataclass(frozen=True)
class SeaState:
    """A named level of the sea-state factor: each disturbance a tuple of values or distributions."""

    name: str
    disturbances: dict[str, tuple[Value, ...]]


@dataclass(frozen=True)
class LeadFactors:
    """A simulated lead boat in every run (``marv sitl --lead``): its missions and option levels are factors."""

    missions: tuple[str, ...]                  # as written (relative to the spec's folder)
    levels: dict[str, tuple[float, ...]]       # LEAD_OPTIONS name -> its levels (one level: fixed)
    warmup_s: float = 0.0                      # --follow-warmup


@dataclass(frozen=True)
class CampaignSpec:
    path: Path
    name: str
    missions: tuple[str, ...]              # as written in the spec (relative to the spec's folder); () with a lead:
                                           # the boat carries the lead's mission
    models: tuple[str, ...]                # BUILTIN_MODEL or a file, as written
    guidance: tuple[int, ...]
    grid_params: dict[str, tuple[float, ...]]
    random_params: dict[str, Distribution]
    fixed_params: dict[str, float]
    sea_states: tuple[SeaState, ...]
    seeds: int
    seed: int
    time_limit_s: float
    duration_s: float | None = None        # `marv sitl --duration`: a simulated-time cap
    base: Path = field(default=Path("."))
    lead: LeadFactors | None = None        # a FOLLOW campaign: the lead boat's factors

    def resolve(self, written: str) -> str:
        """A mission or model path as the runs open it: relative paths are relative to the spec."""
        p = Path(written).expanduser()
        return str(p if p.is_absolute() else (self.base / p).resolve())


def _err(where: str, message: str) -> CampaignSpecError:
    return CampaignSpecError(f"{where}: {message}")


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(where, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise _err(where, f"{value!r} is not finite")
    return float(value)


def _distribution(value: dict, where: str) -> Distribution:
    if len(value) != 1 or next(iter(value)) not in DISTRIBUTIONS:
        raise _err(where, f"a distribution is one of {{uniform: [lo, hi]}}, {{normal: [mean, sd]}}, "
                          f"{{choice: [a, b, ...]}}; got {value!r}")
    kind, args = next(iter(value.items()))
    if not isinstance(args, list) or not args:
        raise _err(f"{where}.{kind}", f"expected a list of numbers, got {args!r}")
    nums = tuple(_number(a, f"{where}.{kind}[{i}]") for i, a in enumerate(args))
    if kind in ("uniform", "normal") and len(nums) != 2:
        raise _err(f"{where}.{kind}", f"expected 2 numbers, got {len(nums)}")
    if kind == "uniform" and not nums[0] < nums[1]:
        raise _err(f"{where}.uniform", f"lower bound {nums[0]:g} is not below upper bound {nums[1]:g}")
    if kind == "normal" and not nums[1] > 0:
        raise _err(f"{where}.normal", f"standard deviation {nums[1]:g} must be positive")
    return Distribution(kind, nums)


def _value(value: object, where: str) -> Value:
    if isinstance(value, dict):
        return _distribution(value, where)
    return _number(value, where)


def _string_list(value: object, where: str, default: list[str]) -> tuple[str, ...]:
    if value is None:
        return tuple(default)
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise _err(where, f"expected a non-empty list of file names, got {value!r}")
    if len(set(value)) != len(value):
        raise _err(where, "lists the same file twice")
    return tuple(value)


def _guidance(value: object, where: str) -> tuple[int, ...]:
    if value is None:
        return (int(definition("MARV_GUIDANCE").default),)
    if not isinstance(value, list) or not value:
        raise _err(where, f"expected a non-empty list of guidance laws, got {value!r}")
    laws = []
    for i, law in enumerate(value):
        if isinstance(law, str) and law in GUIDANCE_LAWS:
            laws.append(GUIDANCE_LAWS[law])
        elif isinstance(law, int) and not isinstance(law, bool) and law in GUIDANCE_NAMES:
            laws.append(law)
        else:
            raise _err(f"{where}[{i}]", f"{law!r} is not a guidance law; use one of "
                                        f"{', '.join(GUIDANCE_LAWS)} (or MARV_GUIDANCE 0-2)")
    if len(set(laws)) != len(laws):
        raise _err(where, "lists the same guidance law twice")
    return tuple(laws)


def _params(value: object, where: str) -> tuple[dict, dict, dict]:
    grid: dict[str, tuple[float, ...]] = {}
    rand: dict[str, Distribution] = {}
    fixed: dict[str, float] = {}
    if value is None:
        return grid, rand, fixed
    if not isinstance(value, dict):
        raise _err(where, f"expected a mapping NAME: value | [levels] | {{distribution}}, got {value!r}")
    for name, levels in value.items():
        at = f"{where}.{name}"
        try:
            pdef = definition(str(name))
        except KeyError as exc:
            raise _err(at, exc.args[0]) from None
        if name == "MARV_GUIDANCE":
            raise _err(at, "vary the guidance law with the top-level 'guidance' list")

        def checked(v: float, at: str) -> float:
            try:
                return pdef.check(v)
            except ValueError as exc:
                raise _err(at, str(exc)) from None

        if isinstance(levels, list):
            if not levels:
                raise _err(at, "an empty list of levels")
            nums = tuple(checked(_number(v, f"{at}[{i}]"), f"{at}[{i}]") for i, v in enumerate(levels))
            if len(set(nums)) != len(nums):
                raise _err(at, "lists the same level twice")
            grid[name] = nums
        elif isinstance(levels, dict):
            dist = _distribution(levels, at)
            if dist.kind == "uniform":
                checked(dist.args[0], at)
                checked(dist.args[1], at)
            elif dist.kind == "choice":
                for i, v in enumerate(dist.args):
                    checked(v, f"{at}.choice[{i}]")
            rand[name] = dist
        else:
            fixed[name] = checked(_number(levels, at), at)
    return grid, rand, fixed


def _sea_states(value: object, where: str) -> tuple[SeaState, ...]:
    if value is None:
        return (SeaState("calm", {}),)
    if not isinstance(value, dict) or not value:
        raise _err(where, f"expected a mapping of named sea states, got {value!r}")
    states = []
    for name, body in value.items():
        at = f"{where}.{name}"
        if not isinstance(name, str) or not name:
            raise _err(at, "a sea state needs a name")
        body = body or {}
        if not isinstance(body, dict):
            raise _err(at, f"expected a mapping of current/wind/waves, got {body!r}")
        dist = {}
        for kind, comps in body.items():
            if kind not in DISTURBANCES:
                raise _err(f"{at}.{kind}", f"unknown disturbance; use {', '.join(DISTURBANCES)}")
            names = DISTURBANCES[kind]
            if isinstance(comps, dict):
                missing = [n for n in names if n not in comps]
                extra = [k for k in comps if k not in names]
                if missing or extra:
                    raise _err(f"{at}.{kind}", f"expected keys {', '.join(names)}"
                                               + (f"; missing {', '.join(missing)}" if missing else "")
                                               + (f"; unknown {', '.join(map(str, extra))}" if extra else ""))
                comps = [comps[n] for n in names]
            if not isinstance(comps, list) or len(comps) != len(names):
                raise _err(f"{at}.{kind}", f"expected [{', '.join(names)}] or a mapping of them, got {comps!r}")
            values = tuple(_value(c, f"{at}.{kind}.{n}") for c, n in zip(comps, names))
            for v, n in zip(values, names):
                if isinstance(v, float) and n in ("speed", "hs") and v < 0:
                    raise _err(f"{at}.{kind}.{n}", f"{v:g} must not be negative")
                if isinstance(v, float) and n == "period" and v <= 0:
                    raise _err(f"{at}.{kind}.{n}", f"{v:g} must be positive")
            dist[kind] = values
        states.append(SeaState(name, dist))
    return tuple(states)


def _lead(value: object, where: str) -> LeadFactors | None:
    """The ``lead:`` mapping: missions (a list), each of LEAD_OPTIONS a number or a list of levels, warmup_s."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise _err(where, f"expected a mapping of missions, {', '.join(LEAD_OPTIONS)}, warmup_s; got {value!r}")
    unknown = sorted(str(k) for k in value if k not in _LEAD_KEYS)
    if unknown:
        raise _err(f"{where}.{unknown[0]}", f"unknown key (known: {', '.join(sorted(_LEAD_KEYS))})")
    if "missions" not in value:
        raise _err(f"{where}.missions", "missing: the lead's mission files")
    missions = _string_list(value["missions"], f"{where}.missions", [])
    levels: dict[str, tuple[float, ...]] = {}
    for name, (_field, lo, hi) in LEAD_OPTIONS.items():
        if name not in value:
            continue
        raw = value[name] if isinstance(value[name], list) else [value[name]]
        if not raw:
            raise _err(f"{where}.{name}", "an empty list of levels")
        nums = tuple(_number(v, f"{where}.{name}[{i}]") for i, v in enumerate(raw))
        for i, v in enumerate(nums):
            if not lo <= v <= hi:
                raise _err(f"{where}.{name}[{i}]", f"{v:g} is outside {lo:g}..{hi:g}")
        if len(set(nums)) != len(nums):
            raise _err(f"{where}.{name}", "lists the same level twice")
        levels[name] = nums
    warmup = _number(value.get("warmup_s", 0.0), f"{where}.warmup_s")
    if warmup < 0:
        raise _err(f"{where}.warmup_s", f"{warmup:g} must not be negative")
    return LeadFactors(missions, levels, warmup)


def _check_files(spec: CampaignSpec, where: str) -> None:
    """Open every mission and model once here, rather than have every run of a bad one fail."""
    from marv_autopilot.files.missions import load_mission
    from marv_autopilot.files.modelfile import load_model

    named = [(f"missions[{i}]", m) for i, m in enumerate(spec.missions)]
    named += [(f"lead.missions[{i}]", m) for i, m in enumerate(spec.lead.missions if spec.lead else ())]
    for at, m in named:
        if not Path(spec.resolve(m)).is_file():
            raise _err(f"{where}: {at}", f"{m}: no such file")
        try:
            load_mission(spec.resolve(m))
        except ValueError as exc:
            raise _err(f"{where}: {at}", str(exc)) from None
    for i, m in enumerate(spec.models):
        if m == BUILTIN_MODEL:
            continue
        if not Path(spec.resolve(m)).is_file():
            raise _err(f"{where}: models[{i}]", f"{m}: no such file (use {BUILTIN_MODEL!r} for the built-in model)")
        try:
            load_model(spec.resolve(m))
        except (ValueError, TypeError, KeyError) as exc:
            raise _err(f"{where}: models[{i}]", str(exc)) from None


def parse_spec(text: str, path: str | Path = "<spec>") -> CampaignSpec:
    """A checked spec from YAML text; relative file names are relative to ``path``'s folder."""
    path = Path(path)
    where = str(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise _err(where, f"not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise _err(where, "expected a mapping of campaign settings")
    unknown = sorted(str(k) for k in data if k not in _TOP_KEYS)
    if unknown:
        raise _err(f"{where}: {unknown[0]}", f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _err(f"{where}: name", f"expected a non-empty string, got {name!r}")
    seeds = data.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise _err(f"{where}: seeds", f"expected a positive number of seeds, got {seeds!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(f"{where}: seed", f"expected a non-negative integer base seed, got {seed!r}")
    if "time_limit_s" not in data:
        raise _err(f"{where}: time_limit_s", "missing: the wall-time limit of one run, in seconds")
    time_limit = _number(data["time_limit_s"], f"{where}: time_limit_s")
    if time_limit <= 0:
        raise _err(f"{where}: time_limit_s", f"{time_limit:g} must be positive")
    duration = data.get("duration_s")
    if duration is not None:
        duration = _number(duration, f"{where}: duration_s")
        if duration <= 0:
            raise _err(f"{where}: duration_s", f"{duration:g} must be positive")
    grid, rand, fixed = _params(data.get("params"), f"{where}: params")
    lead = _lead(data.get("lead"), f"{where}: lead")
    if lead is not None and duration is None:
        raise _err(f"{where}: duration_s", "a campaign with a lead needs it: FOLLOW runs until stopped")
    spec = CampaignSpec(
        path=path, name=name,
        missions=_string_list(data.get("missions"), f"{where}: missions", []) if "missions" in data
        else (() if lead is not None else _missing(where, "missions")),   # with a lead: the lead's mission
        models=_string_list(data.get("models"), f"{where}: models", [BUILTIN_MODEL]),
        guidance=_guidance(data.get("guidance"), f"{where}: guidance"),
        grid_params=grid, random_params=rand, fixed_params=fixed,
        sea_states=_sea_states(data.get("sea_states"), f"{where}: sea_states"),
        seeds=seeds, seed=seed, time_limit_s=time_limit, duration_s=duration,
        base=path.resolve().parent, lead=lead,
    )
    _check_files(spec, where)
    return spec


def _missing(where: str, key: str) -> tuple[str, ...]:
    raise _err(f"{where}: {key}", "missing")


def load_spec(path: str | Path) -> CampaignSpec:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise CampaignSpecError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return parse_spec(text, path)
