"""Vessel model files (``params/*.yaml``): the ``VesselModel`` fields as YAML (or JSON), under an optional
top-level ``model:`` key."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from marv_autopilot.core.model import VesselModel
from marv_autopilot.files.storage import atomic_write_text


def load_model(path: str | Path) -> VesselModel:
    """Read a model file (YAML or JSON; a top-level ``model:`` mapping is accepted too)."""
    text = Path(path).read_text()
    try:
        data = json.loads(text) if str(path).endswith(".json") else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: not a readable model file: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of model parameters")
    data = data.get("model", data)
    return VesselModel.from_dict(data)


def save_model(model: VesselModel, path: str | Path) -> None:
    """Write ``model`` atomically, in the form ``load_model`` reads."""
    atomic_write_text(Path(path), yaml.safe_dump({"model": model.to_dict()}, sort_keys=False))
