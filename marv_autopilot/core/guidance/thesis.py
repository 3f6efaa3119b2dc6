"""The thesis's waypoint guidance (appendix A.1, eqs. 4.14-4.25), faithfully.

Pure pursuit towards W_n with velocity adaptation; inside r_n the heading reference turns along
the next bridge W_n+1 - W_n; leaving r_n after having been inside moves on. On the last
waypoint only the heading-error rule applies, and reaching r_n finishes (sticky): speed 0 and
the reference is the current heading. Two fixes against what the boat ran: the heading error
reaches eq. 4.20 in radians (the thesis's degrees bug), and |h_e| is compared with v_diff (the
pseudo-code's "h_e > v_diff" would ignore errors to port; eq. 4.20 uses |h_e|).
"""

from __future__ import annotations

import math

from marv_autopilot.core.guidance.base import (Adaptation, GuidanceOutput, Leg, Point, bridge_angle,
                                          change_radius, cross_track, heading_error,
                                          heading_error_speed, turn_reduction)


class ThesisGuidance:
    """Appendix A.1; ``update`` once per tick. Keeps the 'has been inside r_n' flag per leg."""

    def __init__(self) -> None:
        self._leg: Leg | None = None
        self._inside = False
        self._finished = False

    def reset(self) -> None:
        self._leg, self._inside, self._finished = None, False, False

    def update(self, t: float, p: Point, psi: float, leg: Leg, a: Adaptation) -> GuidanceOutput:
        if leg != self._leg:
            self._leg, self._inside, self._finished = leg, False, False
        h_wp = (leg.end[0] - p[0], leg.end[1] - p[1])            # eq. 4.14
        h_r = math.atan2(h_wp[1], h_wp[0])                        # eq. 4.15
        dist = math.hypot(*h_wp)
        bearing = h_r
        xtrack = cross_track(p, leg)
        b_v = leg.speed
        if leg.is_last:
            if self._finished or dist < leg.radius:
                self._finished = True
                return GuidanceOutput(speed_ref=0.0, heading_ref=psi, xtrack=xtrack, wp_dist=dist,
                                      target_bearing=bearing, reached=True, finished=True)
            v_r = heading_error_speed(heading_error(psi, h_r), b_v, a)
            return GuidanceOutput(speed_ref=v_r, heading_ref=h_r, xtrack=xtrack, wp_dist=dist,
                                  target_bearing=bearing)
        v_turn = turn_reduction(bridge_angle(leg), b_v, a)       # eqs. 4.17-4.19, 4.23
        if dist < change_radius(leg.radius, b_v, v_turn, a):      # eq. 4.24
            v_r = b_v - v_turn
        else:
            v_r = heading_error_speed(heading_error(psi, h_r), b_v, a)
        reached = False
        if dist < leg.radius:
            self._inside = True
            h_r = math.atan2(leg.next[1] - leg.end[1], leg.next[0] - leg.end[0])
        elif self._inside:
            reached = True
            h_r = math.atan2(leg.next[1] - leg.end[1], leg.next[0] - leg.end[0])
        return GuidanceOutput(speed_ref=v_r, heading_ref=h_r, xtrack=xtrack, wp_dist=dist,
                              target_bearing=bearing, reached=reached)
