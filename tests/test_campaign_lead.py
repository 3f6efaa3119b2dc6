"""FOLLOW campaigns: the lead's missions and options are factors of the design, the printed command is
the same run, and the follow figures reach the results table and the summary (no simulation here)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

import pytest

from marv_autopilot.commands import sitl as sitl_cmd
from marv_autopilot.tools.campaign.design import command_line, expand, sitl_options
from marv_autopilot.tools.campaign.results import FOLLOW_COLUMNS, columns_for, row_for
from marv_autopilot.tools.campaign.spec import CampaignSpecError, parse_spec
from marv_autopilot.tools.campaign.summary import summarise, to_markdown

ROOT = Path(__file__).resolve().parents[1]

SPEC = """
lead:
  missions: [missions/lead/straight.waypoints, missions/lead/turns90.waypoints]
  speed: [3, 15]
  rate_hz: [1, 10]
  latency_s: 0.5
  warmup_s: 30
sea_states:
  calm: {}
  moderate: {current: [0.5, 90]}
time_limit_s: 60
duration_s: 120
"""


def spec_of(text: str = SPEC):
    return parse_spec(text, ROOT / "follow.yaml")


def test_the_leads_missions_and_option_lists_are_factors_and_a_single_value_is_fixed():
    runs = expand(spec_of())
    assert len(runs) == 2 * 2 * 2 * 2
    assert {(r.lead["mission"], r.lead["speed"], r.lead["rate_hz"]) for r in runs} == {
        (m, s, h) for m in ("missions/lead/straight.waypoints", "missions/lead/turns90.waypoints")
        for s in (3.0, 15.0) for h in (1.0, 10.0)}
    opts = sitl_options(spec_of(), runs[0])
    assert opts["lead"] == str(ROOT / "missions/lead/straight.waypoints") and opts["mission"] is None
    assert opts["lead_latency"] == 0.5 and opts["follow_warmup"] == 30.0 and opts["duration"] == 120.0
    assert len({r.run_id for r in runs}) == len(runs)


def test_the_printed_command_of_a_follow_run_is_the_same_run():
    spec = spec_of()
    for run in expand(spec)[::3]:
        parser = argparse.ArgumentParser()
        sitl_cmd.add_arguments(parser)
        args = parser.parse_args(shlex.split(command_line(spec, run))[2:])
        opts = sitl_options(spec, run)
        assert (args.lead, args.lead_speed, args.lead_rate, args.lead_latency) == \
            (opts["lead"], opts["lead_speed"], opts["lead_rate"], opts["lead_latency"])
        assert args.follow_warmup == 30.0 and args.mission is None


@pytest.mark.parametrize("change, message", [
    ("  speed: [3, 15]", "  speed: [3, 40]"),
    ("  rate_hz: [1, 10]", "  rate_hz: [1, 1]"),
    ("  latency_s: 0.5", "  latency: 0.5"),
    ("duration_s: 120", ""),
    ("  missions: [missions/lead/straight.waypoints, missions/lead/turns90.waypoints]",
     "  missions: [missions/lead/nowhere.waypoints]"),
])
def test_a_bad_lead_is_refused_naming_the_key(change: str, message: str):
    with pytest.raises(CampaignSpecError, match="lead|duration_s"):
        spec_of(SPEC.replace(change, message))


def test_follow_figures_are_columns_and_the_summary_has_them_by_lead_factor():
    runs = expand(spec_of())
    columns = columns_for(runs)
    assert "lead.mission" in columns and "lead.speed" in columns and set(FOLLOW_COLUMNS) <= set(columns)
    rows = []
    for k, run in enumerate(runs):
        report = {"completed": False, "xte_rms_m": 0.0, "speed_err_rms_mps": 0.0, "follow_err_rms_m": 1.0 + k,
                  "follow_sep_min_m": 20.0 - k / 10}
        rows.append(row_for(run, "cmd", "ok", None, report))
    table = summarise(rows)
    by_speed = {line["level"]: line for line in table if line["factor"] == "lead.speed"}
    assert set(by_speed) == {"3.0", "15.0"}
    assert table[0]["follow_sep_min_m"] == pytest.approx(20.0 - 15 / 10)
    assert "follow_err_rms_p50_m" in to_markdown(table)


def test_the_shipped_follow_campaign_sweeps_speed_manoeuvres_rate_latency_and_sea():
    spec = parse_spec((ROOT / "examples" / "campaign_follow.yaml").read_text(), ROOT / "examples" / "campaign_follow.yaml")
    lead = spec.lead
    assert min(lead.levels["speed"]) == 3 and max(lead.levels["speed"]) == 15
    assert {Path(m).stem for m in lead.missions} == {"straight", "turns90", "stop_and_go"}
    assert (min(lead.levels["rate_hz"]), max(lead.levels["rate_hz"])) == (1, 10)
    assert (min(lead.levels["latency_s"]), max(lead.levels["latency_s"])) == (0, 0.5)
    assert [s.name for s in spec.sea_states] == ["calm", "moderate"]
    assert len(expand(spec)) == 3 * 3 * 3 * 3 * 2
