"""Where the project's reference data lives: ``shared/`` beside the repository (as CI lays it out),
or wherever ``MARV_SHARED`` points."""

import os
from pathlib import Path

SHARED = Path(os.environ.get("MARV_SHARED", Path(__file__).resolve().parents[2] / "shared"))
DATA = SHARED / "data"
SEA_TRIALS = DATA / "sea-trials"
BAGS = DATA / "ros2-bags"
COURSES = DATA / "marv-ros-courses"
BOAT_DBC = DATA / "marv.dbc"
