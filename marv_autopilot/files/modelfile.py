"""Vessel model files (``params/*.yaml``): the ``VesselModel`` fields as YAML (or JSON), under an optional
top-level ``model:`` key, and beside it an optional ``about:`` mapping that says where the model came from
(``marv sysid --calibrate`` records its base model and the stretch of driving it was calibrated on)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import yaml

from marv_autopilot.core.model import VesselModel
from marv_autopilot.files.storage import atomic_write_text


def _read(path: str | Path) -> dict:
    text = Path(path).read_text()
    try:
        data = json.loads(text) if str(path).endswith(".json") else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: not a readable model file: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of model parameters")
    return data


def load_model(path: str | Path) -> VesselModel:
    """Read a model file (YAML or JSON; a top-level ``model:`` mapping is accepted too)."""
    data = _read(path)
    return VesselModel.from_dict(data.get("model", data))


def save_model(model: VesselModel, path: str | Path, about: dict | None = None) -> None:
    """Write ``model`` atomically, in the form ``load_model`` reads, with ``about`` (its provenance) if given."""
    data: dict = {"model": model.to_dict()}
    if about:
        data["about"] = about
    atomic_write_text(Path(path), yaml.safe_dump(data, sort_keys=False))


def model_identity(path: str | Path | None) -> dict:
    """Which model a command used, for its printed output and its JSON report.

    ``path`` None is the built-in thesis model. A file is named by its path and the first 12 hex
    digits of the SHA-256 of its bytes (two files with the same name but other numbers differ),
    and says whether it is a day's calibration (and of which base model).
    """
    if path is None:
        return {"path": None, "name": "thesis", "sha256": None, "calibrated": False}
    about = _read(path).get("about") or {}
    calibration = about.get("calibration") if isinstance(about, dict) else None
    identity = {"path": str(path), "name": Path(path).name,
                "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12],
                "calibrated": isinstance(calibration, dict)}
    if identity["calibrated"]:
        identity["base"] = calibration.get("base")
    return identity


def describe_identity(identity: dict) -> str:
    """One line for a command's output: ``model: marv_day.yaml (sha256 1a2b..., calibrated on top of ...)``."""
    if identity["path"] is None:
        return "model: thesis (built-in)"
    base = identity.get("base") or "an unnamed base"
    what = f"calibrated on top of {base}" if identity["calibrated"] else "not calibrated"
    return f"model: {identity['path']} (sha256 {identity['sha256']}, {what})"
