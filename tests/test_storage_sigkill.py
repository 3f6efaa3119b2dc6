"""A vehicle killed with SIGKILL mid-write restarts with its old or its new stores, never corrupt.

A child process writes parameters (``ParamStore.set``, which persists each change) and missions
(``MissionStore.save``) in a tight loop, reporting each completed write; after its first parameter
and mission writes it is killed at a random moment. The next start reads the same folder as the
vehicle does and must find, for both stores, exactly the last completed version or the one that was
being written, with no fall-back to defaults. The folder carries over from trial to trial, so every
kill lands on whatever the previous one left.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from marv_autopilot.core.mission.items import MissionType
from marv_autopilot.core.params import ParamStore
from marv_autopilot.files.mission_store import MissionStore
from marv_autopilot.files.storage import CheckedFile

pytestmark = [pytest.mark.slow, pytest.mark.timeout(90)]
TRIALS = 50
LAT0, LON0 = 576667000, 118333000

# The writer: version k of the parameters is WP_SPEED = speed(k); version k of the mission has
# 2 + k % 7 waypoints whose first latitude is LAT0 + k. "p k" / "m k" mean version k is on disk.
WRITER = """
import sys
from marv_autopilot.core.mission.items import MissionItem
from marv_autopilot.files.mission_store import MissionStore
from marv_autopilot.core.params import ParamStore
from marv_autopilot.files.storage import CheckedFile
state, k = sys.argv[1], int(sys.argv[2])
params, store = ParamStore(CheckedFile(state + "/params.json")), MissionStore(state + "/missions")
print("ready", flush=True)
while True:
    k += 1
    params.set("WP_SPEED", {speed})
    print("p", k, flush=True)
    store.save(0, {mission})
    print("m", k, flush=True)
"""
SPEED = "round(0.5 + (k % 1400) * 0.01, 2)"
MISSION = ("[MissionItem(0, 16, 0, x=LAT0, y=LON0)] + [MissionItem(i, 16, 6, x=LAT0 + k + i, y=LON0 - i) "
           "for i in range(1, 2 + k % 7)]")


def speed(k: int) -> float:
    return eval(SPEED, {"k": k})


def mission_first_lat(k: int) -> int:
    return LAT0 + k + 1


def start_writer(state: Path, k: int) -> subprocess.Popen:
    script = f"LAT0, LON0 = {LAT0}, {LON0}\n" + WRITER.format(speed=SPEED, mission=MISSION)
    return subprocess.Popen([sys.executable, "-c", script, str(state), str(k)], stdout=subprocess.PIPE, text=True)


def completed(lines: list[str]) -> dict[str, int]:
    """The last version of each store the writer reported done. The kill may tear the last
    report line (seen once in a CI run: a one-word line); that version's write had finished, and the next one
    is the write in flight the check allows for."""
    done: dict[str, int] = {}
    for n, line in enumerate(lines):
        words = line.split()
        if len(words) != 2 and n == len(lines) - 1:
            break
        kind, k = words
        done[kind] = int(k)
    return done


def test_fifty_kills_mid_write_leave_the_old_or_the_new_version_never_a_corrupt_store(tmp_path):
    rng = random.Random(20261215)
    state = tmp_path / "vehicle"
    last = {"p": 0, "m": 0}            # versions known to be on disk before this trial
    mid_write = 0                       # kills that left only the previous copy (the rename window)
    for trial in range(TRIALS):
        proc = start_writer(state, max(last.values()))
        assert proc.stdout.readline().strip() == "ready"
        # one whole cycle on disk first, so every trial writes however loaded the machine; then a random kill
        first = [proc.stdout.readline().strip() for _ in range(2)]
        time.sleep(rng.uniform(0.0, 0.06))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
        done = completed(first + proc.stdout.read().splitlines())
        proc.stdout.close()
        start = max(last.values())
        # the one write that may have been in flight: the next version of that store
        p_done, m_done = done.get("p", last["p"]), done.get("m", last["m"])
        p_ok = {p_done, (p_done if p_done > start else start) + 1}
        m_ok = {m_done, (m_done if m_done > start else start) + 1}

        params = ParamStore(CheckedFile(state / "params.json"))            # the restart
        missions = MissionStore(state / "missions")
        items = missions.load(MissionType.MISSION)
        assert not any("defaults" in w for w in params.warnings), params.warnings
        assert not any("no good copy" in w or "no mission" in w for w in missions.warnings), missions.warnings
        mid_write += bool(params.warnings or missions.warnings)

        p_versions = {k for k in p_ok if k > 0 and speed(k) == params["WP_SPEED"]}
        assert p_versions or (p_ok == {0, start + 1} and params["WP_SPEED"] == 5.0), \
            f"trial {trial}: WP_SPEED {params['WP_SPEED']} is neither version {sorted(p_ok)}"
        if items is None:   # only before the first mission write ever completed
            assert m_done == 0, f"trial {trial}: mission version {m_done} lost"
            m_version = 0
        else:
            m_version = items[1].x - LAT0 - 1
            assert m_version in m_ok, f"trial {trial}: mission version {m_version} is neither of {sorted(m_ok)}"
            assert len(items) == 2 + m_version % 7, f"trial {trial}: mission version {m_version} is incomplete"
        last = {"p": max(p_versions) if p_versions else 0, "m": m_version}
    assert last["p"] >= TRIALS and last["m"] >= TRIALS   # every trial wrote both stores at least once
    assert mid_write >= TRIALS // 5, f"only {mid_write} kills landed inside a write"
