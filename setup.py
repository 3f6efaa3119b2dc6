"""The build step pyproject.toml cannot declare: the missions and parameter files travel inside the wheel.

In the repository they sit at the top (``missions/``, ``params/``), where a user edits them; an installed
``marv_autopilot`` finds its copies in ``marv_autopilot/bundled/`` (see ``marv_autopilot/files/resources.py``).
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

BUNDLED = {"missions": ("*.plan", "*.waypoints", "examples/*.plan"), "params": ("*.parm", "*.yaml")}


class BuildWithBundledFiles(build_py):
    """``build_py`` that also copies the BUNDLED files into the package being built."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):   # an editable install reads the checkout's own folders
            return
        root = Path(__file__).resolve().parent
        target = Path(self.build_lib) / "marv_autopilot" / "bundled"
        for folder, patterns in BUNDLED.items():
            for pattern in patterns:
                for src in sorted((root / folder).glob(pattern)):
                    dst = target / folder / src.relative_to(root / folder)
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(src, dst)


setup(cmdclass={"build_py": BuildWithBundledFiles})
