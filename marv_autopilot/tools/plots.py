"""The figures a MARV user looks at after a run, as in the thesis's figures 4.5-4.9.

``path.png`` (the track over the planned legs and waypoint acceptance circles, local NED, east
to the right, north up), ``speed.png`` (surge and ground speed against the speed references),
``heading.png`` (heading against its reference), ``throttle.png`` and ``steering.png``. Each
time plot shades the OCU's logging-marker intervals. A figure whose signals are not in the
log is skipped, so a sea-trial CSV or a bag plots what it carries.

Columns read (sea-trial names; signal logs are mapped by ``read_signal_log``): t, north, east
(or lat/lon), yaw, u, sog, throttle_cmd, throttle_tcu_out, steering_angle, steering_cmd,
logging_marker, and from a signal log the references ``u_ref`` or ``speed_ref`` (m/s),
``psi_ref`` or ``yaw_ref`` (rad), the actual actuators ``throttle_actual_pct``/
``steering_actual_deg``, and the active waypoint ``wp_north``/``wp_east``/``wp_radius`` (m).
A run with a simulated lead (``marv sitl --lead``) also has the lead's true track
(``true_lead_north``/``true_lead_east``, drawn on the path beside the boat's) and FOLLOW's offset
error, separation and report age (``foll_true_along``/``_across``/``_sep``, ``lead_heard_age``),
drawn in ``follow.png``.
Rendering is headless (the Agg canvas; no pyplot, no display).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from marv_autopilot.files.segments import Segment
from marv_autopilot.files.signals import marker_intervals
from marv_autopilot.files.storage import atomic_save

DEFAULT_RADIUS_M = 6.0
"""Acceptance radius drawn when a waypoint carries none (the thesis courses use 6 m)."""


@dataclass(frozen=True)
class Waypoint:
    north: float
    east: float
    radius: float = DEFAULT_RADIUS_M
    speed: float | None = None


def waypoints_from_mission(plan, origin: tuple[float, float]) -> list[Waypoint]:
    """The plan's NAV_WAYPOINTs in local NED about ``origin`` (lat, lon), with radius and leg speed."""
    import pymap3d

    from marv_autopilot.core.mission.items import DO_CHANGE_SPEED, NAV_WAYPOINT

    out, speed = [], plan.cruise_speed
    for item in plan.items[1:]:
        if item.command == DO_CHANGE_SPEED and item.param2 > 0:
            speed = float(item.param2)
        elif item.command == NAV_WAYPOINT:
            n, e, _ = pymap3d.geodetic2ned(item.lat, item.lon, 0.0, origin[0], origin[1], 0.0)
            radius = float(item.param2) if item.param2 > 0 else DEFAULT_RADIUS_M
            out.append(Waypoint(float(n), float(e), radius, speed))
    return out


def waypoints_from_log(segment: Segment) -> list[Waypoint]:
    """The course the log names: a segment JSON's ``course``, else the active-waypoint columns."""
    course = segment.meta.get("course") if isinstance(segment.meta, dict) else None
    if course and "columns" in course:
        cols = course["columns"]
        try:
            i_n, i_e = cols.index("north_m"), cols.index("east_m")
            i_r = cols.index("radius_m") if "radius_m" in cols else None
            i_s = cols.index("leg_speed_mps") if "leg_speed_mps" in cols else None
            return [Waypoint(float(w[i_n]), float(w[i_e]), float(w[i_r]) if i_r is not None else DEFAULT_RADIUS_M,
                             float(w[i_s]) if i_s is not None else None) for w in course["waypoints"]]
        except (ValueError, KeyError, IndexError, TypeError):
            return []
    if "wp_north" not in segment or "wp_east" not in segment:
        return []
    out: list[Waypoint] = []
    radius = segment["wp_radius"] if "wp_radius" in segment else np.full(len(segment.t), DEFAULT_RADIUS_M)
    for n, e, r in zip(segment["wp_north"], segment["wp_east"], radius):
        if not (np.isfinite(n) and np.isfinite(e)):
            continue
        if not out or (out[-1].north, out[-1].east) != (float(n), float(e)):
            out.append(Waypoint(float(n), float(e), float(r) if np.isfinite(r) and r > 0 else DEFAULT_RADIUS_M))
    return out


def track(segment: Segment, origin: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(north, east) of the run: about ``origin`` from lat/lon when given and logged, else as logged."""
    if origin is not None and "lat" in segment and "lon" in segment and np.isfinite(segment["lat"]).any():
        import pymap3d

        n, e, _ = pymap3d.geodetic2ned(segment["lat"], segment["lon"], 0.0, origin[0], origin[1], 0.0)
        return np.asarray(n, float), np.asarray(e, float)
    if "north" in segment and "east" in segment:
        return segment["north"], segment["east"]
    return None


def _column(segment: Segment, *names: str) -> tuple[str, np.ndarray] | None:
    for name in names:
        if name in segment and segment[name].dtype != object and np.isfinite(segment[name]).any():
            return name, segment[name]
    return None


def _new(title: str, size: tuple[float, float] = (9.0, 4.0)) -> tuple[Figure, object]:
    fig = Figure(figsize=size, dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _markers(ax, segment: Segment) -> None:
    if "logging_marker" not in segment or segment["logging_marker"].dtype == object:
        return
    for k, (value, t0, t1) in enumerate(marker_intervals(segment.t, segment["logging_marker"])):
        ax.axvspan(t0, t1, color="tab:green", alpha=0.08, label="logging interval" if k == 0 else None)
        ax.text(t0, 1.0, f" {value}", transform=ax.get_xaxis_transform(), va="top", fontsize=7, color="tab:green")


def _save(fig: Figure, out: Path, name: str, written: list[Path]) -> None:
    path = out / name
    fig.tight_layout()
    atomic_save(path, lambda tmp: fig.savefig(tmp, format="png"))
    written.append(path)


def plot_log(segment: Segment, out_dir: str | Path, waypoints: list[Waypoint] | None = None,
             origin: tuple[float, float] | None = None) -> list[Path]:
    """Write the figures ``segment`` has the signals for into ``out_dir``; return their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = segment.t
    written: list[Path] = []
    wps = waypoints if waypoints is not None else waypoints_from_log(segment)
    pos = track(segment, origin)
    if pos is not None and np.isfinite(pos[0]).any():
        fig, ax = _new(f"{segment.name}: path (local NED)", (7.0, 7.0))
        n, e = pos
        if wps:
            ax.plot([w.east for w in wps], [w.north for w in wps], "--", color="0.5", lw=1, label="planned legs")
            for k, w in enumerate(wps):
                ax.add_patch(Circle((w.east, w.north), w.radius, fill=False, color="tab:red", lw=1,
                                    label="acceptance circle" if k == 0 else None))
                ax.annotate(str(k + 1), (w.east, w.north), fontsize=8, ha="center", va="center", color="tab:red")
        ax.plot(e, n, color="tab:blue", lw=1.2, label="track")
        first = int(np.argmax(np.isfinite(n) & np.isfinite(e)))
        ax.plot(e[first], n[first], "o", color="tab:blue", label="start")
        lead = lead_track(segment, pos)
        if lead is not None:
            ax.plot(lead[1], lead[0], color="tab:orange", lw=1.2, label="lead boat's track")
            k = int(np.argmax(np.isfinite(lead[0]) & np.isfinite(lead[1])))
            ax.plot(lead[1][k], lead[0][k], "o", color="tab:orange", label="lead's start")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="best", fontsize=8)
        _save(fig, out, "path.png", written)

    speed = [c for c in (_column(segment, "u"), _column(segment, "sog"),
                         _column(segment, "u_ref", "speed_ref")) if c is not None]
    if speed:
        fig, ax = _new(f"{segment.name}: speed")
        labels = {"u": "surge u", "sog": "speed over ground", "u_ref": "speed reference", "speed_ref": "speed reference"}
        for name, y in speed:
            ax.plot(t, y, lw=1.0, ls="--" if "ref" in name else "-", label=labels[name])
        if wps and any(w.speed for w in wps):
            for s in sorted({w.speed for w in wps if w.speed}):
                ax.axhline(s, color="0.6", lw=0.6, ls=":")
        _markers(ax, segment)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("m/s")
        ax.legend(loc="best", fontsize=8)
        _save(fig, out, "speed.png", written)

    _follow_figure(segment, out, written)

    heading = _column(segment, "yaw")
    if heading is not None:
        fig, ax = _new(f"{segment.name}: heading")
        ax.plot(t, np.degrees(heading[1]) % 360.0, ".", ms=1.5, label="heading psi")
        ref = _column(segment, "psi_ref", "yaw_ref")
        if ref is not None:
            ax.plot(t, np.degrees(ref[1]) % 360.0, ".", ms=1.5, label="heading reference")
        _markers(ax, segment)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("deg (0 = north, clockwise)")
        ax.set_ylim(0, 360)
        ax.legend(loc="best", fontsize=8, markerscale=6)
        _save(fig, out, "heading.png", written)

    for name, title, unit, columns in (
            ("throttle.png", "throttle", "%", (("throttle_cmd", "command"), ("throttle_actual_pct", "actual"),
                                               ("throttle_tcu_out", "TCU output"))),
            ("steering.png", "steering (positive = port)", "deg",
             (("steering_cmd", "command"), ("steering_angle", "measured angle")))):
        present: list[tuple[str, np.ndarray]] = []
        for c, label in columns:     # a mapped alias (throttle_cmd <- throttle_actual_pct) is drawn once
            if c in segment and segment[c].dtype != object and np.isfinite(segment[c]).any() and not any(
                    np.array_equal(segment[c], y, equal_nan=True) for _, y in present):
                present.append((label, segment[c]))
        if not present:
            continue
        fig, ax = _new(f"{segment.name}: {title}")
        for label, y in present:
            ax.plot(t, y, lw=1.0, label=label)
        _markers(ax, segment)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(unit)
        ax.legend(loc="best", fontsize=8)
        _save(fig, out, name, written)
    if not written:
        raise ValueError(f"{segment.name}: nothing to plot (no position, speed, heading, throttle or steering)")
    return written


def lead_track(segment: Segment, pos: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """The lead's (north, east) in the frame the boat's track ``pos`` is drawn in, if the run had a lead.

    The lead is logged in the SITL's frame, like ``north``/``east``; a track drawn about another
    origin (from lat/lon) is shifted by the same amount.
    """
    lead = _column(segment, "true_lead_north")
    if lead is None or "true_lead_east" not in segment:
        return None
    n, e = segment["true_lead_north"], segment["true_lead_east"]
    if "north" in segment and "east" in segment:
        dn, de = pos[0] - segment["north"], pos[1] - segment["east"]
        ok = np.isfinite(dn) & np.isfinite(de)
        if ok.any():
            n, e = n + float(np.median(dn[ok])), e + float(np.median(de[ok]))
    return n, e


def _follow_figure(segment: Segment, out: Path, written: list[Path]) -> None:
    """follow.png: FOLLOW's offset error along and across the lead's track, the separation, the report age."""
    present = [(label, c) for label, c in (("offset error along the lead's track", "foll_true_along"),
                                          ("offset error across it", "foll_true_across"),
                                          ("separation", "foll_true_sep"))
               if _column(segment, c) is not None]
    if not present:
        return
    age = _column(segment, "lead_heard_age")
    fig = Figure(figsize=(9.0, 6.0 if age is not None else 4.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(2 if age is not None else 1, 1, 1)
    ax.set_title(f"{segment.name}: following the lead")
    for label, c in present:
        ax.plot(segment.t, segment[c], lw=1.0, label=label)
    ax.set_ylabel("m")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if age is not None:   # below, not on a twin axis: its sawtooth at the report rate would cover the rest
        ax2 = fig.add_subplot(2, 1, 2, sharex=ax)
        ax2.plot(segment.t, age[1], lw=0.6, color="0.4", label="age of the newest report heard")
        ax2.set_ylabel("s")
        ax2.grid(True, alpha=0.3)
        ax2.legend(loc="best", fontsize=8)
    fig.axes[-1].set_xlabel("t (s)")
    _save(fig, out, "follow.png", written)


def origin_of(segment: Segment) -> tuple[float, float] | None:
    """The log's own local-frame origin (its JSON's, or its first fix), if it has one."""
    frame = segment.meta.get("local_frame") if isinstance(segment.meta, dict) else None
    if frame and math.isfinite(frame.get("origin_lat", math.nan)):
        return float(frame["origin_lat"]), float(frame["origin_lon"])
    if "lat" in segment and "lon" in segment:
        ok = np.isfinite(segment["lat"]) & np.isfinite(segment["lon"])
        if ok.any():
            k = int(np.argmax(ok))
            return float(segment["lat"][k]), float(segment["lon"][k])
    return None
