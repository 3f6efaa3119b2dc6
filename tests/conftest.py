"""Suite-wide settings. The helpers live in the ``tests.support`` package (data paths, the ``marv`` command, the
MAVLink vehicle harness, the lossy UDP proxy); the data they point at is the repository's own ``data/`` folder."""

from __future__ import annotations

from tests.support import DATA, marv_command


def pytest_report_header() -> list[str]:
    """Say which data and which ``marv`` this run tests, so a failure on another machine is easy to place."""
    return [f"marv data: {DATA}", f"marv command: {' '.join(marv_command())}"]
