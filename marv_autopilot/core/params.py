"""Parameters declared once: name, type, default, range, units, description.

This table is the single source: MAVLink's parameter service, the files in ``params/`` and
the docs (``marv params --markdown``) are views of it. ArduPilot names where the meaning is
the same, ``MARV_`` for the rest. The index order is the declaration order and never changes
at run time (clients cache indices).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, Protocol

INT = "int"
FLOAT = "float"
STREAM_LINKS = 4   # links with their own SRn_ stream-rate parameters (ArduPilot: one set per serial port)


@dataclass(frozen=True)
class ParamDef:
    name: str
    type: str           # INT or FLOAT (MAVLink INT32 / REAL32)
    default: float
    min: float
    max: float
    units: str
    description: str

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"parameter name {self.name!r} must be 1-16 characters")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{self.name}: default {self.default} outside [{self.min}, {self.max}]")

    def check(self, value: float) -> float:
        """The value as stored, or ValueError saying why it is refused."""
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{self.name}: {value!r} is not a number") from None
        if not math.isfinite(value):
            raise ValueError(f"{self.name}: {value} is not finite")
        if self.type == INT:
            if value != int(value):
                raise ValueError(f"{self.name}: {value} is not an integer")
            value = float(int(value))
        if not self.min <= value <= self.max:
            raise ValueError(f"{self.name}: {value:g} outside {self.min:g}..{self.max:g} {self.units}".rstrip())
        return value


def _p(name, type_, default, lo, hi, units, description) -> ParamDef:
    return ParamDef(name, type_, float(default), float(lo), float(hi), units, description)


# The table. Group by concern; append within a group, never reorder.
PARAMETERS: tuple[ParamDef, ...] = (
    # --- identity and links ---------------------------------------------------------------
    _p("SYSID_THISMAV", INT, 1, 1, 254, "", "MAVLink system id of this vehicle"),
    _p("SYSID_MYGCS", INT, 255, 1, 255, "", "System id of the ground station whose heartbeats count for FS_GCS"),
    _p("MARV_SIGN_REQ", INT, 1, 0, 1, "", "Once a signing key is set: 1 drops unsigned packets (but RADIO_STATUS "
       "and on ?unsigned=1 links); 0 accepts them too (commissioning; wrong signatures and replays still dropped)"),
    *(_p(f"SR{n}_{group}", INT, -1, -1, 10, "Hz", f"{what} rate on link {n} (URLs counted from 0): -1 built-in "
         "rates, 0 off; a REQUEST_DATA_STREAM on the link overrides it until restart")
      for n in range(STREAM_LINKS) for group, what in (
          ("EXT_STAT", "SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT, NAV_CONTROLLER_OUTPUT"),
          ("POSITION", "GLOBAL_POSITION_INT"), ("RC_CHAN", "SERVO_OUTPUT_RAW"), ("EXTRA1", "ATTITUDE"),
          ("EXTRA2", "VFR_HUD"), ("EXTRA3", "SYSTEM_TIME, BATTERY_STATUS, EKF_STATUS_REPORT"))),
    # --- navigation and mission -----------------------------------------------------------
    _p("WP_SPEED", FLOAT, 5.0, 0.0, 15.0, "m/s", "Default leg speed when a mission item gives none"),
    _p("WP_RADIUS", FLOAT, 15.0, 0.5, 100.0, "m", "Default waypoint acceptance radius"),
    _p("CRUISE_SPEED", FLOAT, 5.0, 0.0, 15.0, "m/s", "Speed in GUIDED, RTL and LOITER re-approach"),
    _p("CRUISE_THROTTLE", FLOAT, 30.0, 0.0, 100.0, "%", "Throttle expected at CRUISE_SPEED (feed-forward hint)"),
    _p("LOIT_RADIUS", FLOAT, 20.0, 1.0, 500.0, "m", "LOITER: distance from the point before re-approaching"),
    _p("LOIT_SPEED", FLOAT, 3.0, 0.0, 10.0, "m/s", "LOITER: highest speed back towards the point"),
    _p("RTL_SPEED", FLOAT, 0.0, 0.0, 15.0, "m/s", "RTL speed; 0 uses CRUISE_SPEED"),
    _p("MIS_DONE_BEHAVE", INT, 0, 0, 3, "", "At mission end: 0 HOLD, 1 LOITER where the boat is, 2 ACRO (HOLD here: nobody steers from shore then), 3 MANUAL"),
    _p("MARV_LEG_WARN", FLOAT, 10_000.0, 100.0, 1_000_000.0, "m", "A mission leg, or a mission point's distance from home, longer than this is warned about (mission check, upload STATUSTEXT): a latitude typo or swapped lat/lon looks like this"),
    _p("MARV_LEG_MAX", FLOAT, 100_000.0, 100.0, 10_000_000.0, "m", "A mission leg, or a mission point's distance from home, longer than this is refused (upload NACK INVALID_PARAM5_X/6_Y): beyond a day's range of the boat"),
    _p("MARV_GUIDANCE", INT, 2, 0, 2, "", "Guidance law: 0 thesis pure pursuit, 1 LOS, 2 integral LOS (default: as good as LOS in calm water, and current and wind leave LOS a steady offset)"),
    _p("MARV_U_MIN", FLOAT, 3.0, 0.0, 10.0, "m/s", "Minimum speed in turns (thesis u_min)"),
    _p("MARV_DELTA_T", FLOAT, 1.0, 0.0, 10.0, "s", "Response delay in the slow-down radius (thesis delta_t)"),
    _p("MARV_V_DIFF", FLOAT, 5.0, 0.0, 90.0, "deg", "Heading error kept at full leg speed (thesis v_diff)"),
    _p("MARV_LOS_LA", FLOAT, 10.0, 1.0, 200.0, "m", "LOS lookahead distance (10 m: back on the short legs after a turn; 20 m left 2-3 m XTE)"),
    _p("MARV_ILOS_KI", FLOAT, 0.02, 0.0, 1.0, "1/s", "Integral LOS gain against current and wind"),
    _p("MARV_TURN_RATE", FLOAT, 20.0, 1.0, 90.0, "deg/s", "LOS turn anticipation: yaw rate assumed in turns onto the next leg (SITL turns at 20-30 deg/s at 3-5 m/s; 10 started turns far too early)"),
    _p("MARV_U_HAIRPIN", FLOAT, 2.0, 0.5, 10.0, "m/s", "LOS/ILOS: speed of turns over 120 deg (the swing past a hairpin is about twice u / yaw rate)"),
    _p("ACRO_TURN_RATE", FLOAT, 30.0, 1.0, 180.0, "deg/s", "ACRO: turn rate at full steering stick (and the cap on STEERING's); a jet ski turns about 30 deg/s"),
    _p("TURN_MAX_G", FLOAT, 0.3, 0.05, 2.0, "g", "Lateral acceleration at full steering stick in STEERING, and the limit on CIRCLE's speed (sqrt(a R))"),
    _p("SIMPLE_TYPE", INT, 0, 0, 1, "", "SIMPLE: the throttle stick points 0 along the heading at entry, 1 north"),
    _p("CIRC_RADIUS", FLOAT, 20.0, 5.0, 500.0, "m", "CIRCLE: radius about the point where the mode was entered"),
    _p("CIRC_SPEED", FLOAT, 0.0, 0.0, 15.0, "m/s", "CIRCLE: speed; 0 uses WP_SPEED"),
    _p("CIRC_DIR", INT, 0, 0, 1, "", "CIRCLE: 0 clockwise, 1 counter-clockwise"),
    _p("LOIT_TYPE", INT, 0, 0, 1, "", "LOITER: 0 bow to the point, the reverse bucket brakes an overshoot (ArduPilot's "
       "forward or reverse); 1 bow to the point, never the bucket. A jet cannot steer astern: no 2 (stern)"),
    _p("LOIT_SPEED_GAIN", FLOAT, 0.5, 0.0, 5.0, "1/s", "LOITER: speed back per metre beyond the drift circle "
       "(LOIT_RADIUS / 3), at least 1 m/s for steerage, at most LOIT_SPEED"),
    _p("SRTL_ACCURACY", FLOAT, 2.0, 0.0, 10.0, "m", "SMART_RTL: breadcrumb spacing and the tolerance of path "
       "simplification and loop pruning"),
    _p("SRTL_POINTS", INT, 300, 0, 500, "", "SMART_RTL: breadcrumbs kept (0 off); when simplified and pruned "
       "the path still fills them, SMART_RTL is unavailable until home is set again (the path starts at home)"),
    # --- FOLLOW (ArduPilot's AP_Follow names; MARV_FOLL_ what a boat at speed needs besides) --------
    _p("FOLL_ENABLE", INT, 0, 0, 1, "", "FOLLOW: 1 allows the mode (0: refused)"),
    _p("FOLL_SYSID", INT, 0, 0, 255, "", "FOLLOW: system id of the lead; 0 the first other system heard publishing "
       "its position (never this vehicle, never SYSID_MYGCS: set the GCS's id here to let a ground station lead)"),
    _p("FOLL_DIST_MAX", FLOAT, 100.0, 1.0, 1000.0, "m", "FOLLOW: a lead farther than this is not followed: the boat "
       "holds where it is (STATUSTEXT) until it is within 95 % of this again; entering FOLLOW is refused"),
    _p("FOLL_OFS_X", FLOAT, 0.0, -100.0, 100.0, "m", "FOLLOW: offset of the boat's point from the lead, north or "
       "forward (FOLL_OFS_TYPE); with both offsets 0 the boat keeps the offset it had on entering"),
    _p("FOLL_OFS_Y", FLOAT, 0.0, -100.0, 100.0, "m", "FOLLOW: offset of the boat's point from the lead, east or "
       "to starboard (FOLL_OFS_TYPE)"),
    _p("FOLL_OFS_TYPE", INT, 0, 0, 1, "", "FOLLOW: offsets 0 north/east, 1 forward/starboard of the lead's heading"),
    _p("FOLL_YAW_BEHAVE", INT, 1, 0, 3, "", "FOLLOW: ArduPilot's 0 none, 1 face the lead, 2 same as the lead, "
       "3 direction of travel, which Rover ignores and so does MARV: a jet boat's bow goes where it sails (the "
       "course to the point, less the boat's own crab); kept for ground stations that set it"),
    _p("FOLL_POS_P", FLOAT, 0.1, 0.01, 1.0, "1/s", "FOLLOW: velocity towards the point per metre of offset error, "
       "added to the lead's velocity"),
    _p("MARV_FOLL_SEP", FLOAT, 10.0, 2.0, 200.0, "m", "FOLLOW: minimum separation from the lead whatever the offset: "
       "the point is kept 1.5 x this away, the speed towards the lead is held to what lets the boat stop short of "
       "it (MARV_FOLL_DECEL), faster or inside it the reverse bucket brakes and backs the boat off"),
    _p("MARV_FOLL_DECEL", FLOAT, 1.0, 0.2, 5.0, "m/s/s", "FOLLOW: deceleration counted on, the lead's and the boat's: "
       "at gap g beyond MARV_FOLL_SEP the boat closes at most at sqrt(2 a g + w^2), w the lead's speed away"),
    _p("MARV_FOLL_TMO", FLOAT, 1.5, 0.2, 30.0, "s", "FOLLOW: report age after which the boat slows (the lead "
       "predicted on), down to zero at MARV_FOLL_HOLD"),
    _p("MARV_FOLL_HOLD", FLOAT, 3.0, 0.5, 60.0, "s", "FOLLOW: report age after which the lead is lost: HOLD "
       "(ArduPilot's follow time-out); also the longest the lead is predicted ahead"),
    _p("MARV_FOLL_LAT", FLOAT, 0.0, 0.0, 5.0, "s", "FOLLOW: one-way latency of the lead's link that its "
       "timestamps cannot show (they give the jitter above the quickest report), added to every report's age"),
    # --- control --------------------------------------------------------------------------
    _p("MARV_LOOP_HZ", INT, 50, 10, 100, "Hz", "Control loop rate"),
    _p("MARV_CTRL_GAINS", INT, 0, 0, 1, "", "0: LQR synthesised from the model; 1: the gains the boat flew"),
    _p("MARV_LQR_QU1", FLOAT, 300.0, 0.0, 1e6, "", "Surge LQR weight on the error integral"),
    _p("MARV_LQR_QU2", FLOAT, 1000.0, 0.0, 1e6, "", "Surge LQR weight on the speed error"),
    _p("MARV_LQR_RU", FLOAT, 1.0, 1e-6, 1e6, "", "Surge LQR input weight"),
    _p("MARV_LQR_QH1", FLOAT, 200.0, 0.0, 1e6, "", "Heading LQR weight on the heading error integral"),
    _p("MARV_LQR_QH2", FLOAT, 1.0, 0.0, 1e6, "", "Heading LQR weight on the heading error"),
    _p("MARV_LQR_QH3", FLOAT, 1.0, 0.0, 1e6, "", "Heading LQR weight on the yaw rate"),
    _p("MARV_LQR_RH", FLOAT, 100.0, 1e-6, 1e6, "", "Heading LQR input weight"),
    _p("MARV_U_SS", FLOAT, 10.0, 1.0, 20.0, "m/s", "Design surge speed for the heading LQR"),
    _p("MARV_GAIN_SCHED", INT, 0, 0, 1, "", "1: re-synthesise the heading LQR for the current speed"),
    _p("MARV_KAW_U", FLOAT, -3.0, -100.0, 100.0, "", "Surge anti-windup back-calculation gain"),
    _p("MARV_KAW_H", FLOAT, 5.0, -100.0, 100.0, "", "Heading anti-windup back-calculation gain"),
    _p("MARV_U_REF_W", FLOAT, 3.6, 0.1, 50.0, "rad/s", "Surge reference prefilter natural frequency"),
    _p("MARV_U_REF_Z", FLOAT, 0.8, 0.1, 5.0, "", "Surge reference prefilter damping"),
    _p("MARV_U_RATE", FLOAT, 1.5, 0.05, 10.0, "m/s/s", "Surge reference rate limit (thesis s_r)"),
    _p("MARV_H_REF_W", FLOAT, 3.0, 0.1, 50.0, "rad/s", "Heading reference prefilter natural frequency"),
    _p("MARV_H_REF_Z", FLOAT, 2.0, 0.1, 5.0, "", "Heading reference prefilter damping"),
    _p("MARV_H_RATE", FLOAT, 22.0, 1.0, 180.0, "deg/s", "Heading reference rate limit (22: tighter hairpins than 20; above 22 the fixed boat gains overshoot a 90 deg step by over 8 deg)"),
    _p("MARV_YAW_LPF", FLOAT, 10.0, 0.1, 100.0, "rad/s", "Yaw-rate measurement low-pass cut-off"),
    _p("MARV_U_FF", INT, 1, 0, 1, "", "1: surge feed-forward, the model's straight-running throttle for the "
       "shaped speed reference (with the adapted thrust scale; LQR gains only); 0: the LQR integrator alone"),
    # --- online adaptation of the model's thrust scale (core.control.adaptation) -------------
    _p("MARV_ADAPT", INT, 0, 0, 1, "", "1: the surge LQR and feed-forward use the fallback EKF's thrust scale "
       "while it is trustworthy; 0: the model's thrust as declared (off: in SITL it bought no measurable "
       "tracking, benchmarks/bench_adaptation.py)"),
    _p("MARV_ADAPT_MIN", FLOAT, 0.6, 0.1, 1.0, "", "Lowest thrust scale (x the model's jet thrust) control adapts to"),
    _p("MARV_ADAPT_MAX", FLOAT, 1.4, 1.0, 5.0, "", "Highest thrust scale control adapts to"),
    _p("MARV_ADAPT_STEP", FLOAT, 0.05, 0.005, 1.0, "", "Change of the thrust-scale estimate that re-synthesises "
       "the surge LQR and feed-forward (smaller changes are not acted on)"),
    _p("MARV_ADAPT_SIG", FLOAT, 0.05, 0.001, 1.0, "", "Largest 1-sigma of the thrust-scale estimate that is acted on"),
    _p("MARV_ADAPT_RATE", FLOAT, 5.0, 0.1, 90.0, "deg/s", "Yaw rate above which (a turn: turn drag, banking) "
       "the thrust-scale estimate is not acted on"),
    # --- limits (enforced once, in marv_autopilot.core.limits) ------------------------------------
    _p("MARV_THR_MAX", FLOAT, 50.0, 0.0, 100.0, "%", "Throttle saturation (the boat flew 50 %, thesis 70 %)"),
    _p("MARV_STEER_MAX", FLOAT, 22.0, 1.0, 25.0, "deg", "Steering angle limit (the ACU setter allowed 22 deg)"),
    _p("MARV_STEER_RATE", FLOAT, 60.0, 1.0, 500.0, "deg/s", "Steering command rate limit"),
    _p("MARV_SPEED_MAX", FLOAT, 12.0, 0.0, 20.0, "m/s", "Maximum speed reference"),
    _p("MARV_REV_MAX", FLOAT, 60.0, 0.0, 100.0, "%", "Reverse lever (bucket) limit for the autopilot's braking; "
       "0: the autopilot never lowers the bucket"),
    # --- failsafes ------------------------------------------------------------------------
    _p("FS_ACTION", INT, 2, 0, 2, "", "Failsafe action: 0 nothing, 1 RTL, 2 HOLD"),
    _p("FS_GCS_ENABLE", INT, 0, 0, 2, "", "GCS-loss failsafe: 0 off, 1 on, 2 on but continue in AUTO"),
    _p("FS_GCS_TIMEOUT", FLOAT, 5.0, 2.0, 120.0, "s", "GCS heartbeat silence before the failsafe"),
    _p("FS_EKF_ACTION", INT, 1, 0, 2, "", "Navigation-loss action: 0 report only, 1 HOLD, 2 HOLD and disarm"),
    _p("FS_TIMEOUT", FLOAT, 0.5, 0.1, 5.0, "s", "Navigation data staleness before the failsafe"),
    _p("FENCE_ENABLE", INT, 0, 0, 1, "", "Geofence enabled"),
    _p("FENCE_ACTION", INT, 2, 0, 2, "", "Fence breach action: 0 report, 1 RTL, 2 HOLD"),
    _p("FENCE_MARGIN", FLOAT, 5.0, 0.0, 100.0, "m", "Distance inside the fence that counts as a breach margin"),
    _p("ARMING_CHECK", INT, 1, 0, 1, "", "1: run pre-arm checks"),
    _p("MARV_FS_LOOP_S", FLOAT, 0.1, 0.03, 0.25, "s", "Gap between control steps that cuts throttle (below the PDU's 0.3 s)"),
    _p("RC_OVERRIDE_TIME", FLOAT, 1.0, 0.2, 10.0, "s", "Shore-side MANUAL_CONTROL / RC_CHANNELS_OVERRIDE silence after which a piloted mode cuts throttle and HOLDs (ArduPilot 3 s; a jet ski covers 10 m a second)"),
    _p("MARV_ARM_WAIT", FLOAT, 30.0, 2.0, 300.0, "s", "How long an arm request waits for the operator's 12 V Auto (COMMAND_ACK IN_PROGRESS meanwhile) before it fails (the ACU's handler waited 30 s)"),
    # --- DbW CAN ----------------------------------------------------------------------------
    _p("MARV_CAN_CMD_HZ", INT, 50, 10, 100, "Hz", "cmdSteeringACU rate while commanding"),
    _p("MARV_CAN_IDLE_HZ", INT, 10, 5, 50, "Hz", "Zero-command rate while waiting for external mode"),
    _p("MARV_CAN_NC_MS", INT, 3000, 500, 10000, "ms", "Unit heartbeat silence before NC"),
    _p("MARV_NCU_CURR", INT, 255, 0, 255, "", "NCU stepper max current (configNCU 641 MAX_CURRENT)"),
    _p("MARV_NCU_STEPS", INT, 200, 1, 10000, "", "NCU full-step resolution (configNCU FULLSTEP_RESOLUTION)"),
    _p("MARV_NCU_ACCEL", INT, 25000, 1, 2000000, "", "NCU max acceleration (configNCU MAX_ACCELERATION)"),
    # --- estimation (INS trust, fallback EKF) ---------------------------------------------------
    _p("EST_INS_MODE", INT, 4, 1, 4, "", "Lowest INS solution mode trusted (4 NAV_POSITION)"),
    _p("EST_AID_TMO", FLOAT, 2.0, 0.0, 60.0, "s", "INS without GNSS position/velocity aiding this long is not trusted"),
    _p("EST_STALE_S", FLOAT, 0.3, 0.05, 5.0, "s", "INS solution older (or frozen) this long is not trusted"),
    _p("EST_INNOV_MAX", FLOAT, 3.0, 0.5, 50.0, "", "Low-passed normalised INS position innovation against the fallback above which the INS is not trusted"),
    _p("EST_INNOV_OK", FLOAT, 1.5, 0.1, 50.0, "", "Low-passed INS innovation below which the INS counts as consistent again (hysteresis under EST_INNOV_MAX)"),
    _p("EST_INNOV_TC", FLOAT, 1.0, 0.05, 30.0, "s", "Time constant of the INS innovation low-pass"),
    _p("EST_RECOVER_S", FLOAT, 3.0, 0.0, 60.0, "s", "INS must be consistent this long before it is trusted again (doubled per relapse within 60 s, up to 8x)"),
    _p("EST_BLEND_S", FLOAT, 2.0, 0.0, 30.0, "s", "Time over which the published state slides to a new source"),
    _p("EST_SPEED_MAX", FLOAT, 25.0, 1.0, 100.0, "m/s", "INS speed above this is implausible for MARV"),
    _p("EST_BOUND_K", FLOAT, 1.3, 1.0, 3.0, "", "Speed bound: the model's thrust times this and its drag over it, from the commanded throttle"),
    _p("EST_BOUND_MRG", FLOAT, 2.5, 0.0, 20.0, "m/s", "Speed bound: margin over the model-reachable speed for current, wind, waves and backing up"),
    _p("EST_USE_GNSS", INT, 1, 0, 1, "", "1: update the fallback from raw GPS1_POS/GPS1_VEL when the INS sends them"),
    _p("EST_EKF_HZ", INT, 10, 5, 100, "Hz", "Fallback EKF step rate"),
    _p("EST_EKF_POS_MAX", FLOAT, 20.0, 1.0, 1000.0, "m", "Fallback position 1-sigma above which its state is flagged untrusted"),
    _p("EST_GATE", FLOAT, 5.0, 1.0, 100.0, "", "EKF innovation gate (Mahalanobis distance per degree of freedom)"),
    _p("EST_Q_POS", FLOAT, 0.05, 0.0, 10.0, "m/rts", "EKF process noise on position"),
    _p("EST_Q_PSI", FLOAT, 0.002, 0.0, 1.0, "rad/rts", "EKF process noise on heading"),
    _p("EST_Q_U", FLOAT, 0.02, 0.0, 10.0, "m/s/rts", "EKF process noise on surge (IMU or model error)"),
    _p("EST_Q_V", FLOAT, 0.1, 0.0, 10.0, "m/s/rts", "EKF process noise on sway (model error)"),
    _p("EST_Q_R", FLOAT, 0.2, 0.0, 10.0, "rad/s/rts", "EKF process noise on yaw rate"),
    _p("EST_Q_BR", FLOAT, 0.0005, 0.0, 1.0, "rad/s/rts", "EKF random walk of the gyro z bias"),
    _p("EST_Q_THRUST", FLOAT, 0.003, 0.0, 1.0, "1/rts", "EKF random walk of the relative jet thrust correction"),
    _p("EST_Q_BV", FLOAT, 0.002, 0.0, 1.0, "rad/rts", "EKF random walk of the sway drift angle b_v (straight-running sway v = b_v u)"),
    _p("EST_R_POS_MIN", FLOAT, 0.5, 0.01, 100.0, "m", "Floor on position measurement 1-sigma (the INS may report 0)"),
    _p("EST_R_VEL_MIN", FLOAT, 0.05, 0.001, 10.0, "m/s", "Floor on velocity measurement 1-sigma"),
    _p("EST_R_HDG_MIN", FLOAT, 0.3, 0.01, 30.0, "deg", "Floor on heading measurement 1-sigma"),
    _p("EST_R_GYRO", FLOAT, 0.005, 0.0001, 1.0, "rad/s", "Gyro z measurement 1-sigma"),
    _p("EST_USE_ACCEL", INT, 1, 0, 1, "", "1: predict the fallback's surge from the IMU x specific force and its sway from the lateral one"),
    _p("EST_ACC_W", FLOAT, 1.0, 0.0, 1.0, "", "Share of the IMU (vs the thrust/drag model) in the surge prediction"),
    _p("EST_Q_BA", FLOAT, 0.002, 0.0, 1.0, "m/s/s/rts", "EKF random walk of the accelerometer x bias"),
    _p("EST_Q_KB", FLOAT, 0.01, 0.0, 1.0, "s/rad/rts", "EKF random walk of the sway drift coefficient k_b (v = k_b u r)"),
    _p("EST_SWAY_TC", FLOAT, 0.5, 0.1, 10.0, "s", "Time over which the fallback's sway settles to the drift law (from where the IMU's lateral acceleration took it)"),
    _p("EST_SWAY_K", FLOAT, -0.4, -2.0, 2.0, "s/rad", "Sway drift coefficient k_b before the fallback has learnt it"),
    _p("EST_DR_SPEED", FLOAT, 0.3, 0.0, 10.0, "m/s", "Model speed error (1-sigma) the fallback's position covariance grows with while dead reckoning"),
    _p("EST_MODEL_U", FLOAT, 3.0, 0.01, 10.0, "m/s", "Fallback: 1-sigma of the tie between the IMU-driven surge and the model's own, per step"),
)

_BY_NAME = {p.name: p for p in PARAMETERS}
if len(_BY_NAME) != len(PARAMETERS):
    raise RuntimeError("duplicate parameter names in the table")


def definition(name: str) -> ParamDef:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown parameter {name!r}") from None


class ParamView(dict):
    """The current values of some parameters, kept so by their store: ``view["WP_RADIUS"]``, read
    at the cost of a plain dict. ``version`` moves at every change of one of them, so whatever is
    worked out from them is worked out again when the version differs from the one it was made at.
    Read-only: values are set in the store, which range-checks, persists and tells every view."""

    def __init__(self, values: dict[str, float]) -> None:
        super().__init__(values)
        self.version = 0

    def _refuse(self, *_args: object, **_kwargs: object) -> None:
        raise TypeError("a parameter view is read-only: set the value in its ParamStore")

    __setitem__ = __delitem__ = __ior__ = update = pop = popitem = clear = setdefault = _refuse

    def get_int(self, name: str) -> int:
        return int(self[name])

    def _changed(self, name: str, value: float) -> None:
        if name in self:
            dict.__setitem__(self, name, value)
            self.version += 1


class Persistence(Protocol):
    """Where a store keeps its values between runs (``files.storage.CheckedFile``: atomic, checksummed)."""

    def load(self) -> tuple[object | None, str | None]:
        """The stored data (None if there is none) and a warning if it had to fall back."""

    def save(self, data: object) -> None:
        """Store ``data`` atomically."""


class ParamStore:
    """Current values, range-checked sets, persistence through ``store``, and live views and listeners."""

    def __init__(self, store: Persistence | None = None) -> None:
        self._values = {p.name: p.default for p in PARAMETERS}
        self._listeners: list[Callable[[str, float], None]] = []
        self._views: list[weakref.ref[ParamView]] = []   # weak: a view lives as long as its reader
        self.store = store
        self.warnings: list[str] = []
        if store is not None:
            data, warning = store.load()
            if warning:
                self.warnings.append(warning)
            if data is not None and not isinstance(data, dict):
                self.warnings.append(f"{store}: not a parameter table; using defaults")
                data = None
            for name, value in (data or {}).items():
                try:
                    self._values[name] = definition(name).check(value)
                except (KeyError, ValueError) as exc:
                    self.warnings.append(f"{store}: ignored stored {exc.args[0]}")

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get_int(self, name: str) -> int:
        return int(self._values[name])

    def __iter__(self) -> Iterator[ParamDef]:
        return iter(PARAMETERS)

    def __len__(self) -> int:
        return len(PARAMETERS)

    def index(self, name: str) -> int:
        return PARAMETERS.index(definition(name))

    def set(self, name: str, value: float, persist: bool = True) -> float:
        """Set after the range check; ValueError (with the reason) leaves the value unchanged."""
        value = definition(name).check(value)
        if self._values[name] != value:
            self._values[name] = value
            if persist:
                self.save()
            self._views = [ref for ref in self._views if ref() is not None]
            for ref in self._views:
                view = ref()
                if view is not None:
                    view._changed(name, value)
            for listener in list(self._listeners):
                listener(name, value)
        return value

    def set_many(self, values: dict[str, float]) -> None:
        checked = {n: definition(n).check(v) for n, v in values.items()}
        for name, value in checked.items():
            self.set(name, value, persist=False)
        self.save()

    def subscribe(self, listener: Callable[[str, float], None]) -> None:
        """``listener(name, value)`` after every change, for edges that must act on one (e.g. log it)."""
        self._listeners.append(listener)

    def view(self, names: Iterable[str] | None = None) -> ParamView:
        """A live view of ``names`` (all parameters if None) for what reads them often: plain reads
        instead of a look-up through the store, current after every ``set``."""
        chosen = tuple(self._values) if names is None else tuple(names)
        view = ParamView({definition(n).name: self._values[n] for n in chosen})
        self._views.append(weakref.ref(view))
        return view

    def save(self) -> None:
        if self.store is not None:
            self.store.save({n: v for n, v in self._values.items() if v != definition(n).default})

    def as_dict(self) -> dict[str, float]:
        return dict(self._values)


def _plain(value: float) -> str:
    """A number as a person writes it: 2000000 rather than 2e+06, 0.02 rather than 0.0200."""
    return str(int(value)) if value == int(value) and abs(value) < 1e15 else f"{value:.10g}"


def markdown_table() -> str:
    rows = ["| index | name | type | default | range | units | description |", "|---|---|---|---|---|---|---|"]
    for i, p in enumerate(PARAMETERS):
        rows.append(f"| {i} | `{p.name}` | {p.type} | {_plain(p.default)} | {_plain(p.min)} .. {_plain(p.max)} "
                    f"| {p.units} | {p.description.replace('|', '/')} |")
    return "\n".join(rows)
