"""One loader for every kind of log a user brings: a sea-trial CSV, a ROS 2 bag folder, or the
project's own signal log. Replay, estimation, sysid and plots all read through ``load_log`` so
that each accepts all three wherever it accepts one.
"""

from __future__ import annotations

from pathlib import Path

from marv_autopilot.files.segments import Segment, load_segment


def load_log(path: str | Path, start: float | None = None, end: float | None = None) -> Segment:
    """Read ``path`` and keep start <= t <= end (seconds from the log's start; t re-based to 0).

    A folder (or a ``.db3``/``metadata.yaml`` in one) is a rosbag2, or else a run's log folder
    (or a ``--log DIR``: its newest run) whose signal log is read; a file starting with the
    signal-log magic line is a signal log; any other file is a sea-trial segment CSV.
    """
    from marv_autopilot.files.bags import is_bag, load_bag
    from marv_autopilot.files.runs import SIGNAL_LOG, signal_log_in
    from marv_autopilot.files.signals import is_signal_log, read_signal_log

    path = Path(path)
    for value, name in ((start, "start"), (end, "end")):
        if value is not None and not (value == value and abs(value) != float("inf")):
            raise ValueError(f"--{name} must be a finite number of seconds, got {value!r}")
    if start is not None and end is not None and end <= start:
        raise ValueError(f"empty window: end {end} s <= start {start} s")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such segment or log")
    if path.is_dir() and not is_bag(path):   # a run's log folder, or a --log DIR: its newest run
        found = signal_log_in(path)
        if found is None:
            raise ValueError(f"{path}: a folder that is neither a ROS 2 bag nor holds a run's {SIGNAL_LOG}")
        path = found
    if is_bag(path):
        segment = load_bag(path, start, end)
    else:
        segment = read_signal_log(path) if is_signal_log(path) else load_segment(path)
        if start is not None or end is not None:
            segment = segment.window(start, end)
    if len(segment.t) == 0:
        raise ValueError(f"{path}: no samples in the window {start}..{end} s")
    return segment
