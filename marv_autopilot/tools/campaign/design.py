"""The expanded design: every run of a campaign, each fixed completely by its run id.

Seeds are shared across the cells of the grid (seed index k is the same ``marv sitl --seed`` in
every cell), and so are the random draws, which come from the run's seed and the name of the
quantity: comparing two guidance laws then compares them in the same waves (common random
numbers), which takes far fewer seeds to tell them apart than independent draws would.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import shlex
import zlib
from dataclasses import dataclass, field

import numpy as np

from marv_autopilot.tools.campaign.spec import (BUILTIN_MODEL, DISTURBANCES, GUIDANCE_NAMES, LEAD_OPTIONS,
                                          CampaignSpec, Distribution, Value)

ID_LENGTH = 12


@dataclass(frozen=True)
class Run:
    """One run: its factor levels (for the table) and the SitlOptions fields that make it."""

    run_id: str
    index: int
    mission: str            # as written in the spec
    model: str
    guidance: str
    sea_state: str
    seed_index: int
    seed: int
    params: dict[str, float]                          # every parameter set on the run
    disturbances: dict[str, tuple[float, ...]]        # the realised current, wind, waves
    options: dict                                     # SitlOptions(**options) is the run
    lead: dict = field(default_factory=dict)          # the lead's mission and option levels (a FOLLOW campaign)


def _draw(dist: Distribution, seed: int, key: str) -> float:
    """A value of ``dist`` fixed by the run's seed and the quantity's name (stable across processes)."""
    rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
    if dist.kind == "uniform":
        x = rng.uniform(*dist.args)
    elif dist.kind == "normal":
        x = rng.normal(*dist.args)
    else:
        x = dist.args[int(rng.integers(len(dist.args)))]
    return float(f"{x:.6g}")   # short enough to print, and the printed value is the value used


def _realise(v: Value, seed: int, key: str) -> float:
    return _draw(v, seed, key) if isinstance(v, Distribution) else v


def run_id_of(options: dict, factors: dict) -> str:
    """A content hash of what determines the run, so ids survive reordering or extending the spec."""
    text = json.dumps({"options": options, "factors": factors}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:ID_LENGTH]


def lead_cells(spec: CampaignSpec) -> list[dict]:
    """Each combination of the lead's factors: {"mission": ..., LEAD_OPTIONS name: level, ...}; [{}] without a lead."""
    if spec.lead is None:
        return [{}]
    names = sorted(spec.lead.levels)
    return [{"mission": m, **dict(zip(names, levels))}
            for m in spec.lead.missions for levels in itertools.product(*(spec.lead.levels[n] for n in names))]


def _lead_options(spec: CampaignSpec, lead: dict) -> dict:
    """The SitlOptions fields of one lead cell."""
    if not lead:
        return {}
    out = {"lead": lead["mission"], "follow_warmup": spec.lead.warmup_s}
    out.update({LEAD_OPTIONS[n][0]: v for n, v in lead.items() if n in LEAD_OPTIONS})
    return out


def expand(spec: CampaignSpec) -> list[Run]:
    """Every run of the spec, in a deterministic order (missions, lead, models, guidance, grid, sea state, seed)."""
    grid_names = sorted(spec.grid_params)
    runs = []
    cells = itertools.product(spec.missions or (None,), lead_cells(spec), spec.models, spec.guidance,
                              itertools.product(*(spec.grid_params[n] for n in grid_names)),
                              spec.sea_states, range(spec.seeds))
    for mission, lead, model, law, levels, sea, k in cells:
        seed = spec.seed + k
        params = dict(spec.fixed_params)
        params.update(zip(grid_names, levels))
        for name in sorted(spec.random_params):
            params[name] = _draw(spec.random_params[name], seed, f"param:{name}")
        params["MARV_GUIDANCE"] = float(law)
        params = dict(sorted(params.items()))
        disturbances = {kind: tuple(_realise(v, seed, f"sea:{sea.name}:{kind}.{comp}")
                                    for v, comp in zip(sea.disturbances[kind], DISTURBANCES[kind]))
                        for kind in DISTURBANCES if kind in sea.disturbances}
        options = {
            "mission": mission, "auto": True, "speedup": 0.0, "until_done": True,
            "duration": spec.duration_s, "seed": seed,
            "current": disturbances.get("current"), "wind": disturbances.get("wind"),
            "waves": disturbances.get("waves"), "params": params,
            "model_file": None if model == BUILTIN_MODEL else model, "mavlink": [],
            **_lead_options(spec, lead),
        }
        factors = {"guidance": GUIDANCE_NAMES[law], "sea_state": sea.name, "seed_index": k}
        runs.append(Run(run_id=run_id_of(options, factors), index=len(runs), mission=mission or "", model=model,
                        guidance=GUIDANCE_NAMES[law], sea_state=sea.name, seed_index=k, seed=seed,
                        params=params, disturbances=disturbances, options=options, lead=lead))
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):   # only when two factor levels make the very same run
        raise ValueError(f"{spec.path}: two cells of the design are the same run; remove the duplicate level")
    return runs


def sitl_options(spec: CampaignSpec, run: Run) -> dict:
    """The SitlOptions fields for ``run`` as a worker opens them: files resolved, the wall limit set."""
    opts = dict(run.options)
    if opts["mission"]:
        opts["mission"] = spec.resolve(run.options["mission"])
    if opts.get("lead"):
        opts["lead"] = spec.resolve(opts["lead"])
    if opts["model_file"]:
        opts["model_file"] = spec.resolve(opts["model_file"])
    opts["wall_limit_s"] = spec.time_limit_s
    return opts


def _num(x: float) -> str:
    return repr(float(x)) if float(x) != int(x) else str(int(x))


def sitl_command(spec: CampaignSpec, run: Run) -> list[str]:
    """The ``marv sitl`` command line that is this run (without the campaign's wall-time limit)."""
    o = sitl_options(spec, run)
    argv = ["marv", "sitl", *(["--mission", o["mission"]] if o["mission"] else []), "--auto", "--speedup", "0",
            "--until-done", "--mavlink", "none", "--seed", str(o["seed"])]
    if o.get("lead"):
        argv += ["--lead", o["lead"], "--follow-warmup", _num(o["follow_warmup"])]
        for name, (option, _lo, _hi) in LEAD_OPTIONS.items():
            if option in o:
                argv += [f"--{option.replace('_', '-')}", _num(o[option])]
    if o["duration"] is not None:
        argv += ["--duration", _num(o["duration"])]
    for kind in DISTURBANCES:
        if o[kind] is not None:
            argv += [f"--{kind}", ",".join(_num(x) for x in o[kind])]
    for name, value in o["params"].items():
        argv += ["--param", f"{name}={_num(value)}"]
    if o["model_file"]:
        argv += ["--model", o["model_file"]]
    argv += ["--report", f"{run.run_id}.json"]
    return argv


def command_line(spec: CampaignSpec, run: Run) -> str:
    return shlex.join(sitl_command(spec, run))
