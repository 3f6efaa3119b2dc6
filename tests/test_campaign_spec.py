"""Campaign specs, their expansion into runs, and the results table (no simulation here)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

import pytest

from marv_autopilot.commands import sitl as sitl_cmd
from marv_autopilot.tools.campaign.design import command_line, expand, sitl_options
from marv_autopilot.tools.campaign.results import ResultsError, ResultsTable, columns_for, read_results, row_for
from marv_autopilot.tools.campaign.spec import CampaignSpecError, parse_spec
from marv_autopilot.tools.campaign.summary import summarise

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "trekant.plan"

BASE = f"""
missions: [{MISSION}]
guidance: [pure_pursuit, los]
params:
  MARV_LOS_LA: [15, 25]
  MARV_U_MIN: {{uniform: [2.0, 4.0]}}
  MARV_V_DIFF: 6
sea_states:
  calm: {{}}
  rough:
    waves: {{hs: 1.0, period: 4.0, from_deg: {{uniform: [0, 360]}}}}
    current: [0.3, 90]
seeds: 3
time_limit_s: 30
"""


def spec_of(text: str = BASE, path: Path = ROOT / "c.yaml"):
    return parse_spec(text, path)


@pytest.mark.parametrize("change, message", [
    ("seeds: 3", "seeds: 0"), ("time_limit_s: 30", "time_limit_s: -1"),
    ("guidance: [pure_pursuit, los]", "guidance: [pure_pursuit, wobble]"),
    ("MARV_LOS_LA: [15, 25]", "MARV_LOS_LA: [15, 900]"),
    ("MARV_LOS_LA: [15, 25]", "MARV_NOPE: [1]"),
    ("MARV_U_MIN: {uniform: [2.0, 4.0]}", "MARV_U_MIN: {uniform: [4.0, 2.0]}"),
    ("MARV_U_MIN: {uniform: [2.0, 4.0]}", "MARV_U_MIN: {poisson: [2.0]}"),
    ("current: [0.3, 90]", "current: [0.3]"),
    ("current: [0.3, 90]", "current: [-0.3, 90]"),
    ("current: [0.3, 90]", "tide: [0.3, 90]"),
    ("hs: 1.0, period: 4.0,", "hs: 1.0, period: .nan,"),
])
def test_a_bad_spec_is_refused_naming_the_key_and_the_fault(change: str, message: str) -> None:
    assert change in BASE
    with pytest.raises(CampaignSpecError) as err:
        spec_of(BASE.replace(change, message))
    key = message.split(":")[0].strip()
    assert str(err.value).startswith(f"{ROOT / 'c.yaml'}: ")
    assert key in str(err.value) or "period" in str(err.value)


def test_missing_files_unknown_keys_and_broken_yaml_are_spec_errors() -> None:
    with pytest.raises(CampaignSpecError, match=r"missions\[0\]: nowhere.plan: no such file"):
        spec_of(BASE.replace(str(MISSION), "nowhere.plan"))
    with pytest.raises(CampaignSpecError, match="seedz: unknown key"):
        spec_of(BASE + "seedz: 4\n")
    with pytest.raises(CampaignSpecError, match="not valid YAML"):
        spec_of("missions: [a\n")
    with pytest.raises(CampaignSpecError, match="time_limit_s: missing"):
        spec_of(BASE.replace("time_limit_s: 30", ""))
    with pytest.raises(CampaignSpecError, match="models.*no such file"):
        spec_of(BASE + "models: [thesis, nomodel.yaml]\n")


def test_the_design_is_the_full_grid_with_seeds_shared_across_cells() -> None:
    runs = expand(spec_of())
    assert len(runs) == 2 * 2 * 2 * 3            # guidance x lookahead x sea state x seeds
    assert len({r.run_id for r in runs}) == len(runs)
    cells = {}
    for r in runs:
        cells.setdefault((r.sea_state, r.seed_index), set()).add(
            (r.seed, r.params["MARV_U_MIN"], r.disturbances.get("waves")))
    # the same seed index meets the same seed and the same random draws in every cell
    assert all(len(v) == 1 for v in cells.values())
    draws = {r.params["MARV_U_MIN"] for r in runs}
    assert len(draws) == 3 and all(2.0 <= d <= 4.0 for d in draws)
    assert all(r.params["MARV_V_DIFF"] == 6 for r in runs)
    rough = [r for r in runs if r.sea_state == "rough"]
    assert all(r.disturbances["current"] == (0.3, 90.0) for r in rough)
    assert all(r.disturbances == {} for r in runs if r.sea_state == "calm")


def test_run_ids_do_not_depend_on_the_order_or_extent_of_the_spec() -> None:
    ids = {r.run_id: r for r in expand(spec_of())}
    again = {r.run_id for r in expand(spec_of())}
    assert set(ids) == again
    reordered = BASE.replace("[pure_pursuit, los]", "[los, pure_pursuit, ilos]").replace("seeds: 3", "seeds: 5")
    more = {r.run_id for r in expand(spec_of(reordered))}
    assert set(ids) < more                      # extending a campaign keeps every finished run's id
    changed = BASE.replace("period: 4.0", "period: 5.0")
    assert {r.run_id for r in expand(spec_of(changed)) if r.sea_state == "rough"}.isdisjoint(ids)


def test_the_printed_marv_sitl_command_is_the_same_run() -> None:
    """Parsed by `marv sitl`'s own parser, the command gives back the run's SitlOptions fields."""
    spec = spec_of()
    for run in expand(spec)[::5]:
        argv = shlex.split(command_line(spec, run))
        assert argv[:2] == ["marv", "sitl"]
        parser = argparse.ArgumentParser()
        sitl_cmd.add_arguments(parser)
        args = parser.parse_args(argv[2:])
        opts = sitl_options(spec, run)
        assert args.mission == opts["mission"] and args.seed == opts["seed"]
        assert args.speedup == 0 and args.until_done and args.auto and args.mavlink == ["none"]
        assert args.waves == opts["waves"] and args.current == opts["current"] and args.wind == opts["wind"]
        assert {k: float(v) for k, v in (p.split("=") for p in args.param)} == opts["params"]
        assert args.model is None and args.duration is None
        assert args.report == f"{run.run_id}.json"


def test_relative_mission_paths_are_relative_to_the_spec(tmp_path: Path) -> None:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "course.plan").write_text(MISSION.read_text())
    spec = spec_of(BASE.replace(str(MISSION), "m/course.plan"), tmp_path / "spec.yaml")
    run = expand(spec)[0]
    assert run.mission == "m/course.plan"
    assert sitl_options(spec, run)["mission"] == str(tmp_path / "m" / "course.plan")


def _rows(runs: list) -> list[dict]:
    return [row_for(r, "cmd", "ok", None, {"completed": True, "xte_rms_m": 1.0 + i, "speed_err_rms_mps": 0.5,
                                             "completion_time_s": 100.0 + i, "min_wp_distance_m": [1.0, 2.5],
                                             "seed": r.seed, "new_figure": 7})
            for i, r in enumerate(runs)]


def test_results_rows_are_appended_and_a_torn_last_row_is_dropped_on_reopening(tmp_path: Path) -> None:
    runs = expand(spec_of())[:4]
    columns = columns_for(runs)
    table = ResultsTable(tmp_path, columns)
    rows = _rows(runs)
    for row in rows[:3]:
        table.append(row)
    with open(tmp_path / "results.csv", "a") as f:     # a kill in the middle of writing row 4
        f.write(rows[3]["run_id"] + ",3,ok,,/some")
    again = ResultsTable(tmp_path, columns)
    assert again.dropped_torn_row
    assert list(again.rows) == [r["run_id"] for r in rows[:3]]
    again.append(rows[3])
    back = read_results(tmp_path)
    assert [r["run_id"] for r in back] == [r["run_id"] for r in rows]
    assert back[0]["min_wp_distance_m"] == "[1.0,2.5]" and back[0]["report_extra"] == '{"new_figure":7}'


def test_a_results_table_of_other_factors_is_not_continued(tmp_path: Path) -> None:
    runs = expand(spec_of())
    ResultsTable(tmp_path, columns_for(runs))
    other = expand(spec_of(BASE.replace("MARV_V_DIFF: 6", "MARV_DELTA_T: 2")))
    with pytest.raises(ResultsError, match="columns are not this spec's"):
        ResultsTable(tmp_path, columns_for(other))


def test_a_multiline_error_stays_on_one_row() -> None:
    run = expand(spec_of())[0]
    row = row_for(run, "cmd", "failed", "Traceback\n  line 1\nValueError: x", None)
    assert row["error"] == "Traceback |   line 1 | ValueError: x" and row["completed"] == ""


def test_the_summary_groups_by_every_varying_factor_and_counts_failures_as_not_completed() -> None:
    runs = expand(spec_of())
    rows = _rows(runs)
    rows[0] = row_for(runs[0], "cmd", "failed", "boom", None)
    table = summarise(rows)
    by = {(t["factor"], t["level"]): t for t in table}
    assert by[("all", "")]["runs"] == 24 and by[("all", "")]["failed"] == 1
    assert by[("all", "")]["completion_rate"] == pytest.approx(23 / 24)
    assert {f for f, _ in by} == {"all", "guidance", "sea_state", "param.MARV_LOS_LA", "param.MARV_U_MIN"}
    assert by[("guidance", "pure_pursuit")]["runs"] == 12
    xte = [1.0 + i for i in range(1, 24)]      # the failed run gives no figures
    assert by[("all", "")]["xte_rms_p50_m"] == pytest.approx(sorted(xte)[11])


def test_unreadable_missions_and_models_are_refused_before_any_run(tmp_path: Path) -> None:
    (tmp_path / "bad.plan").write_text('{"fileType": "Plan"')
    with pytest.raises(CampaignSpecError, match=r"missions\[0\]: .*bad.plan"):
        spec_of(BASE.replace(str(MISSION), "bad.plan"), tmp_path / "c.yaml")
    (tmp_path / "bad.yaml").write_text("model: {no_such_coefficient: 3}\n")
    with pytest.raises(CampaignSpecError, match=r"models\[1\]: unknown model parameter"):
        spec_of(BASE + "models: [thesis, bad.yaml]\n", tmp_path / "c.yaml")


def test_a_model_file_is_a_factor_and_goes_to_marv_sitl_as_model(tmp_path: Path) -> None:
    from marv_autopilot.core.model import THESIS_MODEL
    from marv_autopilot.files.modelfile import save_model
    save_model(THESIS_MODEL, tmp_path / "m.yaml")
    spec = spec_of(BASE + "models: [thesis, m.yaml]\n", tmp_path / "c.yaml")
    runs = expand(spec)
    assert len(runs) == 48 and {r.model for r in runs} == {"thesis", "m.yaml"}
    with_model = next(r for r in runs if r.model == "m.yaml")
    assert sitl_options(spec, with_model)["model_file"] == str(tmp_path / "m.yaml")
    assert f"--model {tmp_path / 'm.yaml'}" in command_line(spec, with_model)
    assert sitl_options(spec, runs[0])["model_file"] is None


@pytest.mark.slow
def test_listing_into_a_pipe_that_closes_early_ends_quietly() -> None:
    """`marv campaign SPEC --list | head -1` ends without a traceback."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "marv_autopilot.cli", "campaign",
                             str(ROOT / "examples" / "campaign_guidance.yaml"), "--list"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()           # the reader goes away before the listing is written, as `head` may
    _out, err = proc.communicate(timeout=60)
    assert b"Traceback" not in err and proc.returncode in (0, 141)
