"""MARV's ROS 2 bags read directly: the same columns and the same replay figures as the CSVs cut from them."""

from __future__ import annotations

import argparse
import json
import shutil
from functools import lru_cache

import numpy as np
import pytest

from marv_autopilot.files.bags import BagError, load_bag
from marv_autopilot.files.logs import load_log
from marv_autopilot.files.segments import load_segment
from sitl import trial_replay as replay

from tests.support import BAGS as _BAGS, SEA_TRIALS as _SEA

pytestmark = pytest.mark.slow

BAGS = str(_BAGS)
SEA_TRIALS = str(_SEA)
PAIRS = [("marv_2021_07_20_zcourse_auto", "dev_0720_zcourse_auto"),
         ("marv_2021_09_23_vastervik_sok_auto", "dev_0923_vastervik_sok_auto")]


@lru_cache(maxsize=None)
def _whole(bag: str):
    return load_bag(f"{BAGS}/{bag}")


@lru_cache(maxsize=None)
def _cut(bag: str, start: float, end: float):
    return load_log(f"{BAGS}/{bag}", start, end)


def _window_of(bag: str, csv_name: str) -> tuple[float, float]:
    """The CSV's interval in the bag's time (its unix_time is the bag's receive clock)."""
    csv = load_segment(f"{SEA_TRIALS}/{csv_name}.csv")
    t0 = _whole(bag).meta["source"]["bag_first_message_unix"]
    return float(csv["unix_time"][0] - t0), float(csv["unix_time"][-1] - t0)


@pytest.mark.parametrize("bag,csv_name", PAIRS)
def test_a_bag_resamples_to_the_columns_of_its_segment_csv(bag: str, csv_name: str) -> None:
    start, end = _window_of(bag, csv_name)
    seg = _cut(bag, start, end + 1e-6)
    csv = load_segment(f"{SEA_TRIALS}/{csv_name}.csv")
    assert len(seg.t) == len(csv.t)
    tolerance = {"north": 0.01, "east": 0.01, "u": 0.01, "v": 0.01, "r": 0.005, "yaw": 0.001,
                 "throttle_cmd": 0.1, "steering_angle": 0.1, "steering_cmd": 0.1, "12v_auto": 0,
                 "logging_marker": 0, "hvp_status": 0, "scenario_state": 0}
    for column, tol in tolerance.items():
        a, b = seg[column], csv[column]
        assert np.array_equal(np.isfinite(a), np.isfinite(b)), column   # the same gaps
        diff = a - b
        if column == "yaw":
            diff = (diff + np.pi) % (2 * np.pi) - np.pi
        assert np.nanmax(np.abs(diff)) <= tol, column


@pytest.mark.parametrize("bag,csv_name", PAIRS)
def test_a_bag_and_its_csv_give_the_same_replay_figures(bag: str, csv_name: str) -> None:
    start, end = _window_of(bag, csv_name)
    from_bag = replay.replay_segment(_cut(bag, start, end + 1e-6))
    from_csv = replay.replay_segment(load_segment(f"{SEA_TRIALS}/{csv_name}.csv"))
    for key in ("rms_u", "rms_v", "rms_r", "final_position_error_m"):
        assert from_bag[key] == pytest.approx(from_csv[key], rel=0.02), key


def test_marv_replay_takes_a_bag_folder_with_a_window(capsys) -> None:
    bag, csv_name = PAIRS[0]
    start, end = _window_of(bag, csv_name)
    parser = argparse.ArgumentParser()
    replay.add_arguments(parser)
    assert replay.run(parser.parse_args([f"{BAGS}/{bag}", "--start", str(start), "--end", str(end + 1e-6),
                                         "--json"])) == 0
    scores = json.loads(capsys.readouterr().out)
    expected = replay.replay_segment(load_segment(f"{SEA_TRIALS}/{csv_name}.csv"))
    assert scores["duration_s"] == pytest.approx(expected["duration_s"], abs=0.06)
    assert scores["rms_u"] == pytest.approx(expected["rms_u"], rel=0.02)


def test_the_whole_bag_reads_with_its_time_from_the_first_message_and_its_topic_prefix() -> None:
    seg = _whole("marv_2021_09_23_vastervik_sok_auto")
    assert seg.meta["topic_prefix"] == "/marv"
    assert seg.t[0] == 0.0 and np.allclose(np.diff(seg.t), 0.05)
    assert 128.0 < seg.duration_s < 129.5
    assert np.isfinite(seg["u"]).mean() > 0.99 and np.nanmax(seg["u"]) > 6.0
    assert _whole("marv_2021_07_20_zcourse_auto").meta["topic_prefix"] == "/waverunner"


def test_load_log_picks_the_bag_reader_for_a_folder_or_the_db3_in_it() -> None:
    bag = f"{BAGS}/{PAIRS[0][0]}"
    seg = load_log(f"{bag}/{PAIRS[0][0]}.db3", 10.0, 20.0)
    assert seg.t[0] == 0.0 and seg.duration_s == pytest.approx(10.0)
    assert np.allclose(seg["u"], load_log(bag, 10.0, 20.0)["u"], equal_nan=True)


def test_a_broken_bag_is_a_clear_error(tmp_path) -> None:
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: [not, a, bag]\n")
    with pytest.raises(BagError, match="not a readable ROS 2 bag"):
        load_bag(broken)
    copy = tmp_path / "garbage"
    shutil.copytree(f"{BAGS}/{PAIRS[0][0]}", copy)
    (copy / f"{PAIRS[0][0]}.db3").write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(BagError, match="not a readable ROS 2 bag"):
        load_bag(copy)
    with pytest.raises(BagError, match="empty window"):
        load_bag(f"{BAGS}/{PAIRS[0][0]}", 500.0, 600.0)
    with pytest.raises(ValueError, match="finite"):
        load_log(f"{BAGS}/{PAIRS[0][0]}", float("nan"))
