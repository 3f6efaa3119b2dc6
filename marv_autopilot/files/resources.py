"""Files the product ships beside its code: the missions (``missions/``) and parameter and model files (``params/``).

A checkout (or an editable install) reads the repository's own folders; an installed wheel carries copies inside
the package, in ``marv_autopilot/bundled/`` (the build step in ``setup.py``), so ``marv`` finds them from any
working directory. The DBC travels as ``canbridge`` package data.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

_BUNDLED = Path(str(files("marv_autopilot"))) / "bundled"
_CHECKOUT = Path(__file__).resolve().parents[2]


def shipped_file(relative: str) -> Path:
    """``relative`` (e.g. ``missions/thesis_course.plan``) in the installed package, else in the checkout."""
    bundled = _BUNDLED / relative
    return bundled if bundled.exists() else _CHECKOUT / relative
