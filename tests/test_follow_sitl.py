"""FOLLOW over UDP in the SITL (hull, DbW units on CAN, INS bytes), in lockstep: a pymavlink script is the
lead boat, publishing GLOBAL_POSITION_INT (with velocity, heading and its own clock) from its own system id
along a line the test computes from the simulated time; unmodified MAVProxy arms, changes the mode and sets
FOLL_DIST_MAX; the simulated operator takes over. Distances are the hull's and the lead's true positions.

The test steps the world itself: the lead's reports and MAVProxy's commands arrive between 10 ms ticks,
and while MAVProxy works the world is paced to a few times real time so that its telemetry stays in step.
"""

from __future__ import annotations

import math
import os
import queue
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from marv_autopilot.app.sitl_runner import SIM_DT, Sitl, SitlOptions  # noqa: E402
from marv_autopilot.core.geo import LocalFrame  # noqa: E402
from marv_autopilot.core.modes import ModeNumber  # noqa: E402
from sitl.operator import parse_event  # noqa: E402
from tests.support import REPO, free_udp_port  # noqa: E402
from tests.test_mavlink_mavproxy import MavProxy  # noqa: E402

FITTED = REPO / "params" / "marv_fitted.yaml"   # the hull with a reverse bucket
LEAD_SYSID = 2
OFFSET = (-30.0, 15.0)                            # FOLL_OFS_X/Y: 30 m astern of the lead, 15 m to its starboard
SPEED = 5.0                                       # m/s
REPORT_HZ = 5.0
STREAMS = ("EXT_STAT", "POSITION", "RC_CHAN", "EXTRA1", "EXTRA2", "EXTRA3")
pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


class LeadBoat:
    """The lead: a pymavlink system of its own on the SITL's port, sailing a line the test sets."""

    def __init__(self, port: int, frame: LocalFrame, start: tuple[float, float], heading: float) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=LEAD_SYSID,
                                               source_component=1, dialect="ardupilotmega")
        self.frame, self.start, self.heading = frame, start, heading
        self.t0, self.speed, self.decel = 0.0, 0.0, 0.0
        self.silent = True                 # until the test lets it publish
        self.last_sent = -1.0
        self._next = 0.0

    def go(self, t: float, speed: float, decel: float = 0.0) -> None:
        """From ``t`` on at ``speed`` (or slowing from it to rest at ``decel``) along its heading."""
        self.start, self.t0, self.speed, self.decel = self.at(t), t, speed, decel

    def _run(self, t: float) -> tuple[float, float]:
        """Distance sailed since ``t0`` and the speed now."""
        dt = t - self.t0
        if self.decel <= 0.0:
            return self.speed * dt, self.speed
        stop = self.speed / self.decel
        dt = min(dt, stop)
        return self.speed * dt - 0.5 * self.decel * dt * dt, self.speed - self.decel * dt

    def at(self, t: float) -> tuple[float, float]:
        s, _ = self._run(t)
        return self.start[0] + s * math.cos(self.heading), self.start[1] + s * math.sin(self.heading)

    def publish(self, t: float) -> None:
        if self.silent or t < self._next:
            return
        if int(t) != int(self.last_sent):
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SURFACE_BOAT, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                         0, 0, 0)
        self._next, self.last_sent = t + 1.0 / REPORT_HZ, t
        lat, lon = self.frame.to_geodetic(*self.at(t))
        _, speed = self._run(t)
        vn, ve = speed * math.cos(self.heading), speed * math.sin(self.heading)
        self.conn.mav.global_position_int_send(int(1000 * (t + 600.0)), round(lat * 1e7), round(lon * 1e7), 0, 0,
                                               round(vn * 100), round(ve * 100), 0,
                                               round(math.degrees(self.heading) % 360 * 100))
        while self.conn.recv_match(blocking=False) is not None:   # what the SITL streams to every peer
            pass


class World:
    def __init__(self, tmp_path) -> None:
        port = free_udp_port()
        params = {"FOLL_ENABLE": 1, "FOLL_OFS_X": OFFSET[0], "FOLL_OFS_Y": OFFSET[1], "FOLL_OFS_TYPE": 1,
                  **{f"SR0_{s}": 2 for s in STREAMS}}
        self.sim = Sitl(SitlOptions(mavlink=[f"udpin:127.0.0.1:{port}"], speedup=0.0, model_file=str(FITTED),
                                    params=params))
        self.frame = LocalFrame(*self.sim.start_geo)
        psi = self.sim.vessel.eta[2]
        x, y = OFFSET                                     # the lead where the boat is on its point
        self.lead = LeadBoat(port, self.frame, (-(x * math.cos(psi) - y * math.sin(psi)),
                                                -(x * math.sin(psi) + y * math.cos(psi))), psi)
        self.mp = MavProxy(port, tmp_path, modules="param,mode,arm")
        self.closest = math.inf
        self.mark = 0

    @property
    def t(self) -> float:
        return self.sim.t

    @property
    def pos(self) -> tuple[float, float]:
        return self.sim.vessel.eta[0], self.sim.vessel.eta[1]

    def separation(self) -> float:
        return math.dist(self.pos, self.lead.at(self.t))

    def run(self, seconds: float, until=None, each=None, pace: float | None = None) -> bool:
        """Step ``seconds`` of simulated time (at most ``pace`` x real time), or until ``until(self)``."""
        wall0, t0 = time.monotonic(), self.t
        for k in range(round(seconds / SIM_DT)):
            self.lead.publish(self.t)
            self.sim.step()
            self.closest = min(self.closest, self.separation())
            if each is not None:
                each(self)
            if until is not None and until(self):
                return True
            if pace and k % 10 == 0:
                ahead = (self.t - t0) / pace - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
        return False

    def command(self, line: str) -> None:
        """Type ``line`` into MAVProxy; what it printed before is read now, so that answers are seen after."""
        self.mavproxy_prints("", seconds=0.0)
        self.mark = len(self.mp.transcript)
        self.mp.cmd(line)

    def mavproxy_prints(self, text: str, seconds: float = 600.0) -> str:
        """Step the world (paced) until MAVProxy prints a line with ``text`` (since the last command)."""
        found = [line for line in self.mp.transcript[self.mark:] if text and text in line]

        def seen(w: World) -> bool:
            while True:
                try:
                    line = w.mp.lines.get_nowait()
                except queue.Empty:
                    return bool(found)
                w.mp.transcript.append(line)
                if text and text in line:
                    found.append(line)

        if found or not text:
            seen(self)
            return found[0] if found else ""
        if not self.run(seconds, until=seen, pace=10.0):
            raise AssertionError(f"MAVProxy never printed {text!r}:\n" + "\n".join(self.mp.transcript[-30:]))
        return found[0]

    def close(self) -> None:
        self.mp.proc.kill()   # nothing of its state is wanted: no need to wait for it to shut down
        self.mp.proc.wait(5)
        self.lead.conn.close()
        self.sim.close()


@pytest.fixture
def world(tmp_path):
    w = World(tmp_path)
    yield w
    w.close()


def point_error(w: World) -> float:
    """The boat's true distance from its true point beside the lead."""
    (ln, le), psi = w.lead.at(w.t), w.lead.heading
    x, y = OFFSET
    return math.dist(w.pos, (ln + x * math.cos(psi) - y * math.sin(psi), le + x * math.sin(psi) + y * math.cos(psi)))


def test_a_pymavlink_lead_is_followed_at_its_offset_kept_apart_from_let_go_of_when_silent_and_mavproxy_drives(world):
    w, mp, vehicle = world, world.mp, world.sim.vehicle
    w.mavproxy_prints("online system 1")                   # no lead yet: FOLLOW is refused with the reason
    w.command("mode FOLLOW")
    assert "DO_SET_MODE: DENIED" in w.mavproxy_prints("DO_SET_MODE")
    refused_at = time.monotonic()
    w.mavproxy_prints("Mode FOLLOW refused: FOLLOW: no lead: no other system publishes its position")
    w.lead.silent = False
    w.command("arm throttle")
    assert w.run(300.0, until=lambda w: vehicle.armed, pace=10.0), mp.transcript[-20:]
    # the same DO_SET_MODE within 3 s (wall) would be a retry, answered as the first was
    w.run(60.0, until=lambda w: time.monotonic() - refused_at > 3.2, pace=10.0)
    w.command("mode FOLLOW")
    w.mavproxy_prints("DO_SET_MODE: ACCEPTED")
    assert vehicle.mode == ModeNumber.FOLLOW

    # takes station at the offset while the lead sails at 5 m/s
    w.lead.go(w.t, SPEED)
    errors: list[float] = []
    w.run(80.0, each=lambda w: errors.append(point_error(w)) if w.t - w.lead.t0 > 60.0 else None)
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert rms < 2.0 and max(errors) < 3.0, f"offset error RMS {rms:.2f} m, worst {max(errors):.2f} m"
    print(f"offset error over the last 20 s at {SPEED:g} m/s: RMS {rms:.2f} m, worst {max(errors):.2f} m")

    # the lead stops hard: the boat stops too, never within MARV_FOLL_SEP of it
    w.lead.go(w.t, SPEED, decel=2.5)
    w.run(30.0)
    assert abs(w.sim.vessel.nu[0]) < 1.0 and vehicle.mode == ModeNumber.FOLLOW
    assert w.closest >= w.sim.params["MARV_FOLL_SEP"], f"came within {w.closest:.1f} m of the lead"

    # FOLL_DIST_MAX below the separation: holding, with a STATUSTEXT; raised again: following
    w.command("param set FOLL_DIST_MAX 20")
    w.mavproxy_prints("beyond FOLL_DIST_MAX 20 m: holding")
    assert vehicle.mode == ModeNumber.FOLLOW and vehicle.follow_state.phase == "too far"
    w.command("param set FOLL_DIST_MAX 100")
    w.mavproxy_prints("lead within FOLL_DIST_MAX again, following")
    w.lead.go(w.t, SPEED)
    w.run(20.0)
    assert point_error(w) < 10.0

    # the operator takes over: MANUAL, whatever FOLLOW wanted
    w.sim.dbw.script.append(parse_event(f"takeover@{w.t + 0.05:.2f}s"))
    w.mavproxy_prints("Operator takeover: 12 V Auto off, MANUAL")
    assert vehicle.mode == ModeNumber.MANUAL and not vehicle.armed and w.sim.output.command.throttle_pct == 0.0

    # engaged again and following, the lead falls silent: slowing after MARV_FOLL_TMO, HOLD at MARV_FOLL_HOLD
    w.lead.go(w.t, 0.0)                                     # waits (however long MAVProxy takes) for the boat
    w.sim.dbw.script.append(parse_event(f"engage@{w.t + 0.05:.2f}s"))
    w.command("arm throttle")
    assert w.run(300.0, until=lambda w: vehicle.armed, pace=10.0), mp.transcript[-20:]
    w.command("mode FOLLOW")
    w.mavproxy_prints("DO_SET_MODE: ACCEPTED")
    w.lead.go(w.t, SPEED)
    w.run(25.0)
    speed_before = w.sim.vessel.nu[0]
    w.lead.silent = True
    slowed: list[float] = []
    assert w.run(5.0, until=lambda w: vehicle.mode == ModeNumber.HOLD,
                 each=lambda w: slowed.append(w.sim.vessel.nu[0]))
    assert w.t - w.lead.last_sent == pytest.approx(w.sim.params["MARV_FOLL_HOLD"], abs=0.1)
    assert slowed[-1] < speed_before - 0.5, (speed_before, slowed[-1])
    w.mavproxy_prints("FOLLOW: lead lost, no report for 3.0 s: HOLD")
    assert any("FOLLOW: no lead report for 1.5 s, slowing" in line for line in mp.transcript)
    w.run(10.0)
    assert w.sim.vessel.nu[0] < 2.5 and w.sim.output.command.throttle_pct == 0.0
    assert w.closest >= w.sim.params["MARV_FOLL_SEP"] and w.sim.stack.endpoint.errors == 0
