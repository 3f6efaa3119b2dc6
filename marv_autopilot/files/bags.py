"""MARV's ROS 2 bags read straight into a ``Segment``, as the sea-trial CSVs were made from them.

A user comes home with a rosbag2 folder, not a CSV. The bag embeds the ``.msg`` text of every
topic, so the types are registered from the bag itself (``rosbags``, an empty type store): no ROS
installation and no MARV message package. The columns and the resampling follow the sea-trial
README exactly (20 Hz grid; linear interpolation not across gaps > 0.25 s for the INS and > 0.5 s
for the drive-by-wire topics; status holds that expire), so a bag and the CSV cut from it replay
the same. The topic prefix (``/waverunner`` in 2021-06/07, ``/marv`` later) is found from the
topics present.

Time: ``t`` is seconds after the bag's first message; ``start``/``end`` pick a window in that
time and the grid starts at ``start``. The INS topics use their own header stamps shifted by the
median (receive - header) offset of the topic, which keeps their exact 50 Hz spacing.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from marv_autopilot.files.segments import Segment

SAMPLE_S = 0.05
INS_GAP_S = 0.25
DBW_GAP_S = 0.5
INS_HOLD_S = 0.25
STATE_HOLD_S = 1.0
MARKER_HOLD_S = 2.0
PREFIXES = ("/waverunner", "/marv")

# column -> (topic suffix, field getter); the topic suffix is absolute if it starts with /sbg
Getter = Callable[[object], float]
_LINEAR: dict[str, tuple[str, Getter, float]] = {
    "lat": ("/sbg/ekf_nav", lambda m: m.position.x, INS_GAP_S),
    "lon": ("/sbg/ekf_nav", lambda m: m.position.y, INS_GAP_S),
    "vel_n": ("/sbg/ekf_nav", lambda m: m.velocity.x, INS_GAP_S),
    "vel_e": ("/sbg/ekf_nav", lambda m: m.velocity.y, INS_GAP_S),
    "vel_acc_n": ("/sbg/ekf_nav", lambda m: m.velocity_accuracy.x, INS_GAP_S),
    "vel_acc_e": ("/sbg/ekf_nav", lambda m: m.velocity_accuracy.y, INS_GAP_S),
    "roll": ("/sbg/ekf_euler", lambda m: m.angle.x, INS_GAP_S),
    "pitch": ("/sbg/ekf_euler", lambda m: m.angle.y, INS_GAP_S),
    "yaw_acc": ("/sbg/ekf_euler", lambda m: m.accuracy.z, INS_GAP_S),
    "r": ("/sbg/imu_data", lambda m: m.gyro.z, INS_GAP_S),
    "ax": ("/sbg/imu_data", lambda m: m.accel.x, INS_GAP_S),
    "ay": ("/sbg/imu_data", lambda m: m.accel.y, INS_GAP_S),
    "throttle_scenario": ("sys/ctrl/cmd_steering", lambda m: m.aps, DBW_GAP_S),
    "_steering_scenario": ("sys/ctrl/cmd_steering", lambda m: m.angle, DBW_GAP_S),
    "throttle_tcu_out": ("sys/log/log1_tcu", lambda m: m.aps_out, DBW_GAP_S),
    "throttle_lever": ("sys/log/log2_tcu", lambda m: m.aps_in, DBW_GAP_S),
    "reverse_lever": ("sys/log/log2_tcu", lambda m: m.rps_in, DBW_GAP_S),
    "steering_angle": ("sys/log/log1_ncu", lambda m: m.angle, DBW_GAP_S),
    "steering_ncu_ref": ("sys/log/log1_ncu", lambda m: m.angle_ref, DBW_GAP_S),
}
_HOLD: dict[str, tuple[str, Getter, float]] = {
    "ekf_solution_mode": ("/sbg/ekf_nav", lambda m: m.status.solution_mode, INS_HOLD_S),
    "hvp_status": ("/sbg/ekf_nav", lambda m: 100 * m.status.heading_valid + 10 * m.status.velocity_valid
                   + m.status.position_valid, INS_HOLD_S),
    "gps1_pos_used": ("/sbg/ekf_nav", lambda m: m.status.gps1_pos_used, INS_HOLD_S),
    "gps1_vel_used": ("/sbg/ekf_nav", lambda m: m.status.gps1_vel_used, INS_HOLD_S),
    "mag_ref_used": ("/sbg/ekf_nav", lambda m: m.status.mag_ref_used, INS_HOLD_S),
    "12v_auto": ("sys/status/state_12V_auto", lambda m: m.data, STATE_HOLD_S),
    "scenario_state": ("sys/ctrl/scenario_state", lambda m: m.data, STATE_HOLD_S),
    "logging_marker": ("sys/status/logging_marker", lambda m: m.data, MARKER_HOLD_S),
}
_YAW = ("/sbg/ekf_euler", lambda m: m.angle.z)


class BagError(ValueError):
    """A folder that is not a readable rosbag2 with the topics a MARV segment needs."""


def is_bag(path: str | Path) -> bool:
    """A rosbag2 folder (its ``metadata.yaml``), or the ``.db3``/``metadata.yaml`` inside one."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").exists()
    return path.suffix in (".db3", ".mcap") or (path.name == "metadata.yaml")


def _read(path: Path) -> tuple[int, str, dict[str, list[tuple[float, float | None, object]]]]:
    """All messages by topic as (receive s, header s or None, message), plus the bag start and prefix."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    by_topic: dict[str, list[tuple[float, float | None, object]]] = {}
    try:
        with Reader(path) as reader:
            types: dict = {}
            for con in reader.connections:
                if con.msgdef is None or not con.msgdef.data:
                    raise BagError(f"{path}: topic {con.topic} has no embedded message definition")
                types.update(get_types_from_msg(con.msgdef.data, con.msgtype))
            store.register(types)
            wanted = [c for c in reader.connections
                      if c.topic.startswith("/sbg/") or "/sys/" in c.topic]
            for con, stamp, raw in reader.messages(connections=wanted):
                msg = store.deserialize_cdr(raw, con.msgtype)
                header = getattr(msg, "header", None)
                hs = header.stamp.sec + header.stamp.nanosec * 1e-9 if header is not None else None
                by_topic.setdefault(con.topic, []).append((stamp * 1e-9, hs, msg))
            start_ns = reader.start_time
    except BagError:
        raise
    except Exception as exc:   # rosbags raises its own error types for bad folders and bytes
        raise BagError(f"{path}: not a readable ROS 2 bag: {exc}") from exc
    prefixes = [p for p in PREFIXES if any(t.startswith(p + "/") for t in by_topic)]
    return start_ns, (prefixes[0] if prefixes else ""), by_topic


def _times(messages: list[tuple[float, float | None, object]], header_time: bool) -> np.ndarray:
    recv = np.array([m[0] for m in messages])
    if not header_time or any(m[1] is None for m in messages):
        return recv
    head = np.array([m[1] for m in messages])
    return head + float(np.median(recv - head))


def _linear(tt: np.ndarray, x: np.ndarray, grid: np.ndarray, gap: float) -> np.ndarray:
    """Linear interpolation that leaves NaN outside the data and across gaps longer than ``gap``."""
    out = np.full(len(grid), np.nan)
    if len(tt) == 0:
        return out
    order = np.argsort(tt, kind="stable")
    tt, x = tt[order], x[order]
    i = np.searchsorted(tt, grid, side="right") - 1
    exact = (i >= 0) & (tt[np.clip(i, 0, None)] == grid)
    inside = (i >= 0) & (i < len(tt) - 1)
    j = np.clip(i, 0, len(tt) - 2) if len(tt) > 1 else np.zeros_like(i)
    if len(tt) > 1:
        t0, t1 = tt[j], tt[j + 1]
        ok = inside & (t1 - t0 <= gap) & (t1 > t0)
        w = np.where(ok, (grid - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
        out[ok] = (x[j] + w * (x[j + 1] - x[j]))[ok]
    out[exact] = x[np.clip(i, 0, None)][exact]
    return out


def _hold(tt: np.ndarray, x: np.ndarray, grid: np.ndarray, expiry: float) -> np.ndarray:
    out = np.full(len(grid), np.nan)
    if len(tt) == 0:
        return out
    order = np.argsort(tt, kind="stable")
    tt, x = tt[order], x[order]
    i = np.searchsorted(tt, grid, side="right") - 1
    ok = (i >= 0) & (grid - tt[np.clip(i, 0, None)] <= expiry)
    out[ok] = x[np.clip(i, 0, None)][ok]
    return out


def load_bag(path: str | Path, start: float | None = None, end: float | None = None) -> Segment:
    """Read a MARV rosbag2 folder into the sea-trial columns, on the 20 Hz grid from ``start`` s."""
    path = Path(path)
    if path.is_file():
        path = path.parent
    if not (path / "metadata.yaml").exists():
        raise BagError(f"{path}: not a rosbag2 folder (no metadata.yaml)")
    start_ns, prefix, topics = _read(path)
    t_bag = start_ns * 1e-9
    last = max((m[-1][0] for m in topics.values() if m), default=t_bag)
    t_start = 0.0 if start is None else float(start)
    t_end = last - t_bag if end is None else min(float(end), last - t_bag)
    if not (np.isfinite(t_start) and np.isfinite(t_end)) or t_end <= t_start:
        raise BagError(f"{path}: empty window {t_start}..{t_end} s (the bag lasts {last - t_bag:.1f} s)")
    n = int(np.floor((t_end - t_start) / SAMPLE_S + 1e-9)) + 1
    grid_rel = t_start + SAMPLE_S * np.arange(n)
    grid = t_bag + grid_rel

    def topic(name: str) -> list:
        return topics.get(name if name.startswith("/") else f"{prefix}/{name}", [])

    def series(name: str, get: Getter) -> tuple[np.ndarray, np.ndarray]:
        msgs = topic(name)
        tt = _times(msgs, name.startswith("/sbg/"))
        return tt, np.array([float(get(m[2])) for m in msgs])

    if not topic("/sbg/ekf_nav") or not topic("/sbg/ekf_euler"):
        raise BagError(f"{path}: no /sbg/ekf_nav and /sbg/ekf_euler topics; not a MARV bag")
    cols: dict[str, np.ndarray] = {"t": grid_rel - t_start, "unix_time": grid}
    for name, (tp, get, gap) in _LINEAR.items():
        cols[name] = _linear(*series(tp, get), grid, gap)
    for name, (tp, get, expiry) in _HOLD.items():
        cols[name] = _hold(*series(tp, get), grid, expiry)
    tt, yaw = series(*_YAW)
    yaw_grid = _linear(tt, np.unwrap(yaw), grid, INS_GAP_S)
    cols["yaw"] = np.pi - (np.pi - yaw_grid) % (2.0 * np.pi)   # wrapped to (-pi, pi]
    _derive(cols)
    meta = {"source": {"bag": str(path), "bag_first_message_unix": t_bag,
                       "interval_s_after_bag_first_message": [t_start, float(grid_rel[-1])]},
            "topic_prefix": prefix}
    if np.isfinite(cols["lat"]).any():
        k = int(np.argmax(np.isfinite(cols["lat"]) & np.isfinite(cols["lon"])))
        meta["local_frame"] = {"origin_lat": float(cols["lat"][k]), "origin_lon": float(cols["lon"][k])}
    return Segment(path.name, cols, meta)


def _derive(cols: dict[str, np.ndarray]) -> None:
    """The derived columns of the sea-trial README: local NED, body velocity, driving inputs."""
    import pymap3d

    lat, lon = cols["lat"], cols["lon"]
    fix = np.isfinite(lat) & np.isfinite(lon)
    north = np.full(len(lat), np.nan)
    east = np.full(len(lat), np.nan)
    if fix.any():
        k = int(np.argmax(fix))
        e, n, _ = pymap3d.geodetic2enu(lat[fix], lon[fix], 0.0, lat[k], lon[k], 0.0)
        north[fix], east[fix] = n, e
    cols["north"], cols["east"] = north, east
    vn, ve, yaw = cols["vel_n"], cols["vel_e"], cols["yaw"]
    cols["sog"] = np.hypot(vn, ve)
    cols["u"] = vn * np.cos(yaw) + ve * np.sin(yaw)
    cols["v"] = -vn * np.sin(yaw) + ve * np.cos(yaw)
    auto = cols["12v_auto"]
    scen, lever = cols["throttle_scenario"], cols["throttle_lever"]
    fallback = np.where(np.isfinite(scen), scen, lever)
    cols["throttle_cmd"] = np.where(auto == 1, scen, np.where(auto == 0, lever, fallback))
    cols["steering_cmd"] = np.where(auto == 1, cols.pop("_steering_scenario"), np.nan)
