"""What every guidance law takes and gives, and the thesis's velocity adaptation.

A law gets the vessel's local position and heading and the active ``Leg`` (from the sequencer
or a mode) and returns a ``GuidanceOutput``: speed and heading references, the numbers the
ground station shows, and whether the leg's waypoint is done. Laws never touch actuators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marv_autopilot.core.geo import wrap_pi

Point = tuple[float, float]  # (north, east) in metres


@dataclass(frozen=True, slots=True)
class Leg:
    """One bridge S -> W_n at speed b_v,n; ``next`` is W_n+1, None where the path stops at W_n."""

    start: Point
    end: Point
    speed: float
    radius: float
    next: Point | None = None

    @property
    def is_last(self) -> bool:
        return self.next is None


@dataclass(slots=True)
class GuidanceOutput:
    speed_ref: float        # m/s
    heading_ref: float      # rad, clockwise from north
    xtrack: float           # m, + when the vessel is to starboard of the leg
    wp_dist: float          # m, to the leg's waypoint
    target_bearing: float   # rad, from the vessel to the waypoint
    reached: bool = False   # the waypoint is done: move on to the next leg
    finished: bool = False  # the last waypoint is reached: stop


@dataclass(frozen=True, slots=True)
class Adaptation:
    """Thesis velocity-adaptation parameters (u_min, delta_t, s_r in SI; v_diff in rad), and the
    LOS laws' hairpin turn speed (None: u_min)."""

    u_min: float
    delta_t: float
    s_r: float
    v_diff: float
    u_hairpin: float | None = None


def cross_track(p: Point, leg: Leg) -> float:
    """Signed distance of p from the line S -> W_n (+ to starboard), Fossen's y_e."""
    pi_p = math.atan2(leg.end[1] - leg.start[1], leg.end[0] - leg.start[0])
    return -(p[0] - leg.start[0]) * math.sin(pi_p) + (p[1] - leg.start[1]) * math.cos(pi_p)


def bridge_angle(leg: Leg) -> float:
    """alpha, eq. 4.19: angle between b_n and b_n+1 (0 when they are parallel, or degenerate)."""
    if leg.next is None:
        return 0.0
    bn = (leg.end[0] - leg.start[0], leg.end[1] - leg.start[1])
    bn1 = (leg.next[0] - leg.end[0], leg.next[1] - leg.end[1])
    norm = math.hypot(*bn) * math.hypot(*bn1)
    if norm == 0.0:
        return 0.0  # duplicate waypoints (the boat's code divided by zero here)
    return math.acos(max(-1.0, min(1.0, (bn[0] * bn1[0] + bn[1] * bn1[1]) / norm)))


def turn_reduction(alpha: float, b_v: float, a: Adaptation) -> float:
    """v_turn, eq. 4.23: how much slower than b_v the turn onto the next bridge is taken."""
    return math.sin(0.5 * abs(alpha)) * (b_v - a.u_min)


def change_radius(r_n: float, b_v: float, v_turn: float, a: Adaptation) -> float:
    """v_c,n, eq. 4.24: where slowing down for the turn starts."""
    return r_n + a.delta_t * b_v + v_turn**2 / (2.0 * a.s_r)


def heading_error_speed(h_e: float, b_v: float, a: Adaptation, clamp: bool = False) -> float:
    """Eqs. 4.20-4.22: b_v within +-v_diff of the reference heading, slower (towards u_min) beyond.

    h_e must be in radians (the boat's bug fed it in degrees). As printed, sin(0.5|h_e| - v_diff)
    is negative for v_diff < |h_e| < 2 v_diff, so v_r rises a little above b_v there; ``clamp``
    keeps v_r <= b_v, as the thesis says it should be.
    """
    if abs(h_e) <= a.v_diff:
        return b_v
    v_red = math.sin(0.5 * abs(h_e) - a.v_diff) * (b_v - a.u_min)
    if clamp:
        v_red = max(v_red, 0.0)
    return b_v - v_red


def heading_error(psi: float, h_r: float) -> float:
    """h_e = psi - h_r wrapped to [-pi, pi) (eq. 4.16)."""
    return wrap_pi(psi - h_r)
