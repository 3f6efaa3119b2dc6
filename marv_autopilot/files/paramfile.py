"""Parameter files (``params/*.parm``): read as MAVProxy, Mission Planner and QGC write them, and the
defaults file written from the table."""

from __future__ import annotations

from pathlib import Path

from marv_autopilot.core.params import INT, PARAMETERS, definition
from marv_autopilot.files.storage import atomic_write_text


def load_param_file(path: str | Path) -> dict[str, float]:
    """Read a parameter file as MAVProxy (``NAME VALUE``), Mission Planner (``NAME,VALUE``) and
    QGC (``sysid compid NAME VALUE TYPE``) write them.

    Every value is range-checked against the table; a bad file raises one ValueError listing
    each bad line as ``path:line: reason`` so that all of them can be fixed in one go.
    """
    try:
        text = Path(path).read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file") from None
    except OSError as exc:
        raise ValueError(f"{path}: {exc.strerror}") from None
    values: dict[str, float] = {}
    errors: list[str] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        try:
            if len(parts) == 2:
                name, value = parts
            elif len(parts) == 5:
                sysid, compid, name, value, type_ = parts
                if not (sysid.isdigit() and compid.isdigit() and type_.isdigit() and 1 <= int(type_) <= 10):
                    raise ValueError(f"expected 'sysid compid NAME VALUE TYPE' with integer ids and a "
                                     f"MAV_PARAM_TYPE 1..10, got {raw.strip()!r}")
            else:
                raise ValueError(f"expected 'NAME VALUE' or 'sysid compid NAME VALUE TYPE', got {raw.strip()!r}")
            values[name] = definition(name).check(value)
        except (KeyError, ValueError) as exc:
            errors.append(f"{path}:{lineno}: {exc.args[0]}")
    if errors:
        raise ValueError("\n".join(errors))
    return values


def write_defaults_file(path: str | Path) -> None:
    """Write ``params/defaults.parm``: every parameter with its default and description."""
    lines = ["# MARV Autopilot default parameters (generated from marv_autopilot/core/params.py)"]
    for p in PARAMETERS:
        value = int(p.default) if p.type == INT else p.default
        lines.append(f"# {p.description} [{p.min:g}..{p.max:g}] {p.units}".rstrip())
        lines.append(f"{p.name} {value}")
    atomic_write_text(Path(path), "\n".join(lines) + "\n")
