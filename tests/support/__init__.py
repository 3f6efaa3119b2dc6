"""What the tests share: the repository's own data folders and the ``marv`` command under test.

The helpers too large for ``conftest.py`` live beside this file: ``mavlink_harness`` (the real vehicle on loopback
UDP) and ``lossy_proxy`` (a lossy UDP link). Everything here is relative to the repository, never to a folder beside it.
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "data"
SEA_TRIALS = DATA / "sea-trials"
BAGS = DATA / "ros2-bags"
COURSES = DATA / "marv-ros-courses"
BOAT_DBC = DATA / "boat" / "marv.dbc"


def marv_command() -> list[str]:
    """The ``marv`` installed next to the running interpreter, else the same CLI through ``-m``."""
    script = Path(sys.executable).with_name("marv")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "marv_autopilot.cli"]


def free_udp_port() -> int:
    """A UDP port on the loopback that nothing holds now (the kernel's pick), for a vehicle under test."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]
