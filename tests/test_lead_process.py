"""``marv lead`` as a process of its own: a ground station on UDP hears it as a second system beside
the boat, a surface boat publishing its position and velocity at the rate asked for."""

from __future__ import annotations

import json
import subprocess
import time

import pytest
from pymavlink import mavutil

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from tests.support import REPO, free_udp_port, marv_command

pytestmark = pytest.mark.slow


def test_a_ground_station_hears_the_lead_and_the_boat_as_two_systems():
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega")
    boat = Sitl(SitlOptions(mavlink=[f"udpout:127.0.0.1:{port}"], speedup=1.0))
    boat.start()
    lead = subprocess.Popen([*marv_command(), "lead", str(REPO / "missions/lead/straight.waypoints"),
                             "--mavlink", f"udpout:127.0.0.1:{port}", "--lead-sysid", "7", "--lead-rate", "5",
                             "--lead-speed", "10", "--duration", "8"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        heartbeats: dict[int, int] = {}
        positions = []
        end = time.monotonic() + 20
        while time.monotonic() < end and lead.poll() is None:
            msg = gcs.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT":
                heartbeats[msg.get_srcSystem()] = msg.type
            elif msg.get_srcSystem() == 7:
                positions.append((time.monotonic(), msg))
        out, err = lead.communicate(timeout=20)
    finally:
        if lead.poll() is None:
            lead.kill()
        boat.close()
        gcs.close()
    assert lead.returncode == 0, err
    assert heartbeats.get(7) == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT       # the lead ...
    assert heartbeats.get(1) == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT       # ... beside the boat
    span = positions[-1][0] - positions[0][0]
    assert len(positions) / span == pytest.approx(5.0, rel=0.25)
    last = positions[-1][1]
    assert last.vx > 500 and abs(last.vy) < 50 and last.hdg in (0, 35999, 1)   # north at > 5 m/s, heading 0
    stamps = [m.time_boot_ms for _, m in positions]
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] == pytest.approx(span * 1000, rel=0.2)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["sim_time_s"] >= 8.0 and summary["north_m"] > 30.0


def test_marv_lead_refuses_a_bad_option_with_the_reason():
    result = subprocess.run([*marv_command(), "lead", str(REPO / "missions/lead/straight.waypoints"),
                             "--lead-loss", "1.5", "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "loss" in result.stderr
