"""Line-of-sight path following on the legs (Fossen), plain and integral, with rounded corners; the design
(ILOS, corners, hairpins, when a waypoint counts as reached) is in docs/guidance.md.
"""

from __future__ import annotations

import math

from marv_autopilot.core.guidance.base import (Adaptation, GuidanceOutput, Leg, Point, bridge_angle,
                                          heading_error, heading_error_speed, turn_reduction)
from marv_autopilot.core.limits import clamp


HAIRPIN = math.radians(120.0)   # turns sharper than this are hairpins (no usable bisector)
ALIGNED = math.radians(30.0)    # in a hairpin, heading this close to the next leg counts as done
INNER = 0.85                    # the anticipated arc passes W_n within this share of the radius
CLOSE = 0.15                    # within this share of the radius a waypoint counts as reached anyway
CLOSE_MIN_M = 1.0               # ... and always within this distance (m), whatever the radius
U_FLOOR = 0.5                   # m/s, lowest turn speed used for the arc radius


class LosGuidance:
    """LOS, or with ``integral`` the integral LOS with crab-angle compensation, along the active leg."""

    def __init__(self, integral: bool) -> None:
        self.integral = integral
        self.reset()

    def reset(self) -> None:
        self.y_int = 0.0
        self._leg: Leg | None = None
        self._t: float | None = None
        self._finished = self._turning = self._missed = False
        self._v: float | None = None  # the last speed reference, for its rate limit
        self._dist: float | None = None  # the last distance to W_n
        self._carry: float | None = None  # the turn speed of the corner just left, until aligned
        self._geometry: tuple = ()           # the active leg's own numbers (see _leg_geometry)
        self._turn: tuple[float, float] = (0.0, 0.0)   # its corner: u_turn, anticipation ...
        self._turn_key: tuple | None = None  # ... for these (adaptation, turn rate, lag)

    def update(self, t: float, p: Point, psi: float, leg: Leg, a: Adaptation, lookahead: float,
               ki: float, turn_rate: float, lag: float = 0.0, crab: float = 0.0) -> GuidanceOutput:
        if leg != self._leg:
            self._leg, self.y_int, self._finished, self._turning, self._missed = leg, 0.0, False, False, False
            self._dist = None
            self._geometry = self._leg_geometry(leg)
            self._turn_key = None
        dt = 0.0 if self._t is None else clamp(t - self._t, 0.0, 1.0)
        self._t = t
        length, pi_p, c_p, s_p, alpha, hairpin, pi_n, c_n, s_n, bn, be = self._geometry
        to_n, to_e = leg.end[0] - p[0], leg.end[1] - p[1]
        dist = math.hypot(to_n, to_e)
        bearing = math.atan2(to_e, to_n)
        if length < 1e-6:  # degenerate leg: pursue the point
            pi_p, along, y_e = bearing, 0.0, 0.0
            if not leg.is_last:
                c_p, s_p = math.cos(pi_p), math.sin(pi_p)
                bn, be = (c_p, s_p) if hairpin else (c_p + c_n, s_p + s_n)
        else:
            rn, re = p[0] - leg.start[0], p[1] - leg.start[1]
            along = rn * c_p + re * s_p
            y_e = -rn * s_p + re * c_p
        remaining = length - along
        kappa = ki if self.integral else 0.0
        if kappa > 0.0 and dt > 0.0:
            lead = y_e + kappa * self.y_int
            self.y_int += dt * lookahead**2 * y_e / (lookahead**2 + lead**2)
            bound = lookahead / kappa  # at most 45 deg of correction
            self.y_int = clamp(self.y_int, -bound, bound)
        crab = crab if self.integral else 0.0
        psi_d = pi_p - math.atan((y_e + kappa * self.y_int) / lookahead) - crab
        b_v = leg.speed
        inside = dist < leg.radius
        if leg.is_last:  # done well inside the circle, so that a position error cannot leave it outside
            if self._finished or dist < INNER * leg.radius:
                self._finished = True
                self._v = 0.0
                return GuidanceOutput(speed_ref=0.0, heading_ref=psi, xtrack=y_e, wp_dist=dist,
                                      target_bearing=bearing, reached=True, finished=True)
            if length >= 1e-6 and remaining <= 0.0:
                psi_d = bearing  # past W_n outside its circle: go back to it
            v_r = self._finish_turn(heading_error_speed(heading_error(psi, psi_d), b_v, a, clamp=True), psi, psi_d)
            v_r = min(v_r, self.approach_speed(remaining, INNER * leg.radius, a.u_min, a))
            return GuidanceOutput(speed_ref=self._ramp(v_r, a.s_r, dt), heading_ref=psi_d, xtrack=y_e,
                                  wp_dist=dist, target_bearing=bearing)
        turn_key = (a, turn_rate, lag)
        if turn_key != self._turn_key:
            self._turn_key, self._turn = turn_key, self._corner(leg, a, turn_rate, lag, alpha, hairpin, length)
        u_turn, anticipation = self._turn
        if remaining <= anticipation:
            self._turning = True      # committed: no flip-flop if the turn carries it back out
        if self._turning and hairpin:
            psi_d = pi_n - crab       # a full-rate turn: LOS onto the next leg would cut inside it
        elif self._turning:           # into the turn: steer onto the next leg already
            y_n = -(p[0] - leg.end[0]) * s_n + (p[1] - leg.end[1]) * c_n
            psi_d = pi_n - math.atan(y_n / lookahead) - crab
        # past the corner's bisector (for a hairpin the perpendicular at W_n) the turn is done
        crossed = (p[0] - leg.end[0]) * bn + (p[1] - leg.end[1]) * be >= 0.0
        aligned = hairpin and self._turning and abs(heading_error(psi, pi_n)) < ALIGNED
        # a hairpin turned early passes W_n mid-turn: its closest approach inside the circle counts
        receding = hairpin and self._turning and self._dist is not None and dist > self._dist
        self._dist = dist
        # so close that the corner's geometry no longer matters (a slow or stationary boat)
        close = dist < max(CLOSE * leg.radius, CLOSE_MIN_M)
        reached = inside and (crossed or aligned or receding or close)
        if (crossed or aligned) and not inside:
            self._missed = True
        if self._missed:              # passed W_n outside its circle: back to it before going on
            psi_d = bearing
        v_r = heading_error_speed(heading_error(psi, psi_d), b_v, a, clamp=True)
        v_r = self._finish_turn(v_r, psi, psi_d)
        if reached:
            self._carry = u_turn
        if self._turning or self._missed:
            v_r = min(v_r, u_turn)
        else:
            v_r = min(v_r, self.approach_speed(remaining - anticipation, 0.0, u_turn, a))
        return GuidanceOutput(speed_ref=self._ramp(v_r, a.s_r, dt), heading_ref=psi_d, xtrack=y_e, wp_dist=dist,
                              target_bearing=bearing, reached=reached)

    @staticmethod
    def _leg_geometry(leg: Leg) -> tuple:
        """What depends on the leg alone, worked out once per leg rather than at every step:
        (length, pi_p, cos pi_p, sin pi_p, alpha, hairpin, pi_n, cos pi_n, sin pi_n, bisector north,
        bisector east); a degenerate leg's bisector follows the bearing, so ``update`` works it out."""
        dn, de = leg.end[0] - leg.start[0], leg.end[1] - leg.start[1]
        length = math.hypot(dn, de)
        pi_p = math.atan2(de, dn)
        c_p, s_p = math.cos(pi_p), math.sin(pi_p)
        if leg.is_last:
            return length, pi_p, c_p, s_p, 0.0, False, None, None, None, None, None
        alpha = bridge_angle(leg)
        hairpin = alpha > HAIRPIN
        pi_n = math.atan2(leg.next[1] - leg.end[1], leg.next[0] - leg.end[0])
        c_n, s_n = math.cos(pi_n), math.sin(pi_n)
        bn, be = (c_p, s_p) if hairpin else (c_p + c_n, s_p + s_n)
        return length, pi_p, c_p, s_p, alpha, hairpin, pi_n, c_n, s_n, bn, be

    def _corner(self, leg: Leg, a: Adaptation, turn_rate: float, lag: float, alpha: float, hairpin: bool,
                length: float) -> tuple[float, float]:
        """(u_turn, anticipation) of the corner at W_n for these parameters."""
        b_v = leg.speed
        if hairpin:
            u_turn = a.u_min if a.u_hairpin is None else a.u_hairpin
        else:
            u_turn = max(b_v - turn_reduction(alpha, b_v, a), a.u_min)
        u_turn = clamp(u_turn, U_FLOOR, b_v) if b_v > 0.0 else 0.0
        return u_turn, self.anticipation(alpha, u_turn, turn_rate, lag, length, leg.radius)

    def _finish_turn(self, v_r: float, psi: float, psi_d: float) -> float:
        """A corner switched mid-turn (a hairpin at its closest approach) is finished at its turn
        speed: speeding up before the heading is round would widen the arc."""
        if self._carry is not None and abs(heading_error(psi, psi_d)) > ALIGNED:
            return min(v_r, self._carry)
        self._carry = None
        return v_r

    def _ramp(self, v_r: float, rate: float, dt: float) -> float:
        """Rate-limit the speed reference at s_r (from the first demand: the surge loop's own
        limiter ramps the engagement from the measured speed)."""
        if self._v is None:
            self._v = v_r
        step = rate * dt
        self._v += clamp(v_r - self._v, -step, step)
        return self._v

    @staticmethod
    def approach_speed(distance: float, margin: float, v_end: float, a: Adaptation) -> float:
        """The fastest speed from which slowing at s_r (after delta_t) reaches v_end ``distance``
        further on (less ``margin``): the deceleration curve v^2 = v_end^2 + 2 s_r d."""
        d = max(distance - margin - a.delta_t * v_end, 0.0)
        return math.sqrt(v_end**2 + 2.0 * a.s_r * d)

    @staticmethod
    def anticipation(alpha: float, u_turn: float, turn_rate: float, lag: float, length: float,
                     radius: float = math.inf) -> float:
        """Along-track distance before W_n where the turn starts: the tangent length of an arc of
        radius R = u_turn / turn_rate, cut where the arc would pass W_n further than INNER times its
        acceptance radius (a circle of radius R centred R abeam, d before W_n, comes within
        sqrt(d^2 + R^2) - R of it), plus the heading reference's lag, and at most half the leg."""
        if turn_rate <= 0.0 or alpha <= 0.0:
            return 0.0
        r = u_turn / turn_rate
        tangent = r * math.tan(0.5 * min(alpha, math.radians(179.0)))
        inner = INNER * radius
        reach = math.sqrt((inner + r) ** 2 - r**2) if math.isfinite(radius) else math.inf
        return min(min(tangent, reach) + u_turn * lag, 0.5 * length)
