"""A non-editable install of the repository flies the default mission from a directory with nothing of the
repository in it: the missions, parameter files and DBC travel inside the installed packages."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import REPO

pytestmark = pytest.mark.slow

NOT_BUILT = shutil.ignore_patterns(".git", ".venv", "data", "build", "dist", "*.egg-info", "__pycache__",
                                   ".pytest_cache", ".hypothesis")


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``pip install --no-deps --target`` of a copy of the repository (the copy keeps the checkout clean)."""
    root = tmp_path_factory.mktemp("install")
    source, site = root / "source", root / "site"
    shutil.copytree(REPO, source, ignore=NOT_BUILT)
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site),
                           str(source)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return site


def _env(site: Path) -> dict[str, str]:
    """The environment of a user: the installed packages on the path, none of the project's variables."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MARV") and k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    return env


def test_the_installed_packages_carry_the_default_mission_parameters_and_dbc(installed: Path, tmp_path) -> None:
    probe = ("import marv_autopilot.wire.dbc, marv_autopilot.app.sitl_runner as s; "
             "print(s.__file__); print(s.DEFAULT_MISSION); print(marv_autopilot.wire.dbc.DBC_PATH)")
    done = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=_env(installed),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    for path in map(Path, done.stdout.split()):
        assert path.is_relative_to(installed) and path.is_file(), path
    bundled = installed / "marv_autopilot" / "bundled"
    assert (bundled / "params" / "marv_fitted.yaml").is_file() and (bundled / "params" / "defaults.parm").is_file()
    assert not (installed / "missions").exists() and not (installed / "params").exists()


def test_the_installed_marv_flies_the_default_mission_to_the_end_from_an_unrelated_directory(installed: Path,
                                                                                            tmp_path) -> None:
    done = subprocess.run([str(installed / "bin" / "marv"), "sitl", "--auto", "--until-done", "--speedup", "0",
                           "--mavlink", "none", "--report", "report.json"],
                          cwd=tmp_path, env=_env(installed), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["completed"] and report["waypoints_reached"] == report["waypoints_total"] == 26
