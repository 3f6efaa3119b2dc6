"""`marv run`: the boat entry point, against simulated DbW units on the bus and an INS on a serial pty."""

import math
import os
import pty
import subprocess
import sys
import threading
import time
import tty

import can
import pytest

from marv_autopilot.app.boat import BoatApp
from marv_autopilot.core.mission.items import MissionType
from marv_autopilot.files.mission_store import MissionStore
from marv_autopilot.files.missions import load_mission
from sitl.dbw import DbwSimulation
from sitl.ins import InsSimulator

pytestmark = pytest.mark.slow

REF = (57.6667, 11.8333)


def test_marv_run_refuses_to_start_when_the_can_bus_cannot_be_opened():
    proc = subprocess.run([sys.executable, "-m", "marv_autopilot.cli", "run", "--can-interface", "socketcan",
                           "--can-channel", "nosuch0", "--ins", "none", "--duration", "1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "cannot open the CAN bus" in proc.stderr and "nosuch0" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_marv_run_refuses_to_start_when_the_ins_port_cannot_be_opened():
    proc = subprocess.run([sys.executable, "-m", "marv_autopilot.cli", "run", "--can-interface", "virtual",
                           "--can-channel", "boat-test-noins", "--ins", "/dev/no-such-tty", "--duration", "1",
                           "--mavlink", "udpout:127.0.0.1:14998"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "cannot open the INS" in proc.stderr


@pytest.mark.timeout(60)
def test_the_boat_app_takes_control_through_the_pdu_interlock_and_hands_it_back_on_takeover(tmp_path):
    plan = load_mission("missions/thesis_course.plan")
    MissionStore(tmp_path).save(MissionType.MISSION, plan.items)
    channel = f"boat-test-{os.getpid()}"
    master, slave = pty.openpty()
    tty.setraw(slave)
    units_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    app_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    dbw = DbwSimulation(units_bus, seed=1, operator=["start@1s", "takeover@7s"])
    ins = InsSimulator(1, *REF)
    app = BoatApp(app_bus, REF, ins_port=os.ttyname(slave), mavlink=[], state_dir=tmp_path)
    stop = threading.Event()
    seen = []

    def world():
        t0 = time.monotonic()
        while not stop.is_set():
            t = time.monotonic() - t0
            dbw.step(t)
            os.write(master, ins.step(t, 0.0, 0.0, math.radians(60), 0.0, 0.0, 0.0))
            seen.append((t, dbw.pdu.mode.name, dbw.line_on, app.stack.vehicle.armed))
            time.sleep(0.005)

    sim = threading.Thread(target=world, daemon=True)
    sim.start()
    try:
        app.run(duration=10.0)
    finally:
        stop.set()
        sim.join(5)
        app.close()
        units_bus.shutdown()
        os.close(master)
        os.close(slave)
    armed_times = [t for t, _mode, _line, armed in seen if armed]
    assert armed_times, "the operator's start on the OCU never armed the autopilot"
    assert min(armed_times) < 6.0
    assert any(mode == "RUNNING" and line for _t, mode, line, _a in seen)
    after = [(mode, armed) for t, mode, _line, armed in seen if t > 8.0]
    assert after and all(not armed for _mode, armed in after), "still armed after the operator took over"
