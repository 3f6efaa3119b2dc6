"""Station keeping and SMART_RTL in the SITL (hull, DbW units on CAN, INS bytes), commanded by a
pymavlink ground station over UDP, in lockstep: the test steps the simulated world itself, so
ten simulated minutes take seconds and nothing depends on the machine's load.

The boat sails the shipped thesis course (the SITL's OCU start, the operator engaging 12 V Auto),
then the ground station sends RTL or SMART_RTL. Distances are the hull's true position from the
point where it started (home: the first trusted fix, taken before it moved).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from marv_autopilot.app.sitl_runner import SIM_DT, Sitl, SitlOptions  # noqa: E402
from marv_autopilot.core.modes import ModeNumber  # noqa: E402
from tests.support import free_udp_port  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FITTED = ROOT / "params" / "marv_fitted.yaml"   # the fitted hull: it has the reverse bucket
MARGIN_M = 5.0   # beyond LOIT_RADIUS: the drift out before the jet has turned and pushed back
TURN_BACK_S = 15.0   # SMART_RTL starts at speed heading away: a jet turns round on a circle ~20 m across
pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


class World:
    """The SITL stepped by the test, with a pymavlink ground station on its MAVLink port."""

    def __init__(self, **options) -> None:
        port = free_udp_port()
        self.sim = Sitl(SitlOptions(mavlink=[f"udpin:127.0.0.1:{port}"], auto=True, speedup=0.0,
                                    model_file=str(FITTED), **options))
        self.gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                              dialect="ardupilotmega")
        self.texts: list[str] = []
        self.acks: dict[int, int] = {}
        self.modes: list[int] = []
        self._beat()

    def _beat(self) -> None:
        self.gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    @property
    def pos(self) -> tuple[float, float]:
        north, east, _ = self.sim.vessel.eta
        return north, east

    def run(self, seconds: float, until=None, each=None) -> bool:
        """Step the world ``seconds`` (or until ``until(self)``), reading what the GCS receives."""
        steps = int(round(seconds / SIM_DT))
        for k in range(steps):
            self.sim.step()
            if k % 5 == 0:
                self._read()
            if k % 100 == 0:
                self._beat()
            if each is not None:
                each(self)
            if until is not None and until(self):
                return True
        return False

    def _read(self) -> None:
        while (msg := self.gcs.recv_match(blocking=False)) is not None:
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                self.texts.append(msg.text)
            elif kind == "COMMAND_ACK":
                self.acks[msg.command] = msg.result
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.modes.append(msg.custom_mode)

    def command(self, command: int, *params: float) -> int | None:
        self.acks.pop(command, None)
        p = list(params) + [0.0] * (7 - len(params))
        self.gcs.mav.command_long_send(1, 1, command, 0, *p)
        self.run(1.0, until=lambda w: command in w.acks)
        return self.acks.get(command)

    def close(self) -> None:
        self.gcs.close()
        self.sim.close()


@pytest.fixture
def world_in(request):
    worlds = []

    def make(**options) -> World:
        worlds.append(World(**options))
        return worlds[-1]

    yield make
    for w in worlds:
        w.close()


def test_after_rtl_the_boat_stays_near_home_for_ten_minutes_in_current_and_wind(world_in):
    w = world_in(current=(0.5, 90.0), wind=(8.0, 200.0))
    assert w.run(120.0, until=lambda w: math.hypot(*w.pos) > 150.0), "the boat never sailed out"
    assert w.command(mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavutil.mavlink.MAV_RESULT_ACCEPTED
    assert w.run(180.0, until=lambda w: "Reached destination" in w.texts), w.texts[-5:]
    radius = w.sim.params["LOIT_RADIUS"]
    worst = [0.0]
    w.modes.clear()

    def track(w: World) -> None:
        worst[0] = max(worst[0], math.hypot(*w.pos))

    w.run(600.0, each=track)
    assert worst[0] < radius + MARGIN_M, f"{worst[0]:.1f} m from home"
    assert w.sim.output.armed and w.modes and set(w.modes) == {ModeNumber.RTL}   # still RTL: it keeps station


def test_smart_rtl_sails_home_along_the_path_it_came(world_in):
    w = world_in(current=(0.5, 90.0), wind=(8.0, 200.0))
    outbound: list[tuple[float, float]] = []
    w.run(150.0, each=lambda w: outbound.append(w.pos) if w.sim._k % 50 == 0 else None)
    assert math.hypot(*w.pos) > 150.0
    w.gcs.mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ModeNumber.SMART_RTL)
    assert w.run(2.0, until=lambda w: w.modes and w.modes[-1] == ModeNumber.SMART_RTL)
    started, off_path = w.sim.t, []

    def track(w: World) -> None:
        if w.sim._k % 50 == 0 and w.sim.t - started > TURN_BACK_S:
            off_path.append(min(math.dist(w.pos, p) for p in outbound))

    assert w.run(300.0, until=lambda w: "Reached destination" in w.texts, each=track), w.texts[-5:]
    assert math.hypot(*w.pos) < w.sim.params["WP_RADIUS"] + MARGIN_M
    # every half second of the way back, once turned round, it was near where it had sailed out:
    # mostly on it, and never farther off than the swing of a hairpin taken at the RTL speed
    off_path.sort()
    assert off_path[len(off_path) // 2] < 3.0, f"median {off_path[len(off_path) // 2]:.1f} m off the path"
    assert off_path[-1] < w.sim.params["WP_RADIUS"] + MARGIN_M, f"{off_path[-1]:.1f} m off the path sailed"
