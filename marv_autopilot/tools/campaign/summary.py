"""The campaign summary: figures grouped by each factor, as CSV, markdown and box plots.

Failed runs count against the completion rate but give no figures (they have none worth
averaging); completion time is over the runs that completed.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from marv_autopilot.files.storage import atomic_save, atomic_write_text
from marv_autopilot.tools.campaign.results import OK

FACTOR_COLUMNS = ["mission", "model", "guidance", "sea_state"]
SUMMARY_COLUMNS = ["factor", "level", "runs", "failed", "completion_rate", "xte_rms_p50_m", "xte_rms_p95_m",
                   "speed_err_rms_p50_mps", "completion_time_p50_s", "completion_time_p95_s"]
FOLLOW_SUMMARY = ["follow_err_rms_p50_m", "follow_err_rms_p95_m", "follow_sep_min_m"]
"""A FOLLOW campaign's columns besides: the offset error RMS over its runs, and the closest any run came."""
PLOT_FILE = "xte_by_guidance_sea_state.png"


def _float(cell: str) -> float:
    try:
        x = float(cell)
    except (TypeError, ValueError):
        return math.nan
    return x


def _pct(values: list[float], q: float) -> float:
    values = [v for v in values if math.isfinite(v)]
    return float(np.percentile(values, q)) if values else math.nan


def group_stats(rows: list[dict[str, str]]) -> dict[str, float]:
    ok = [r for r in rows if r["status"] == OK]
    completed = [r for r in ok if r["completed"] == "true"]
    xte = [_float(r["xte_rms_m"]) for r in ok]
    times = [_float(r["completion_time_s"]) for r in completed]
    follow = {}
    if rows and "follow_err_rms_m" in rows[0]:
        seps = [v for v in (_float(r["follow_sep_min_m"]) for r in ok) if math.isfinite(v)]
        follow = {"follow_err_rms_p50_m": _pct([_float(r["follow_err_rms_m"]) for r in ok], 50),
                  "follow_err_rms_p95_m": _pct([_float(r["follow_err_rms_m"]) for r in ok], 95),
                  "follow_sep_min_m": min(seps) if seps else math.nan}
    return {
        **follow,
        "runs": len(rows),
        "failed": len(rows) - len(ok),
        "completion_rate": len(completed) / len(rows) if rows else math.nan,
        "xte_rms_p50_m": _pct(xte, 50),
        "xte_rms_p95_m": _pct(xte, 95),
        "speed_err_rms_p50_mps": _pct([_float(r["speed_err_rms_mps"]) for r in ok], 50),
        "completion_time_p50_s": _pct(times, 50),
        "completion_time_p95_s": _pct(times, 95),
    }


def factors_of(rows: list[dict[str, str]]) -> list[str]:
    """The columns that vary in this campaign: the named factors, then the gridded parameters."""
    first = rows[0] if rows else {}
    params = sorted(c for c in first if c.startswith("param.") and c != "param.MARV_GUIDANCE")
    lead = [c for c in first if c.startswith("lead.")]
    return [c for c in FACTOR_COLUMNS + lead + params if len({r[c] for r in rows}) > 1]


def summarise(rows: list[dict[str, str]]) -> list[dict[str, object]]:
    """One line for all runs, then one per level of every factor that varies."""
    table = [{"factor": "all", "level": "", **group_stats(rows)}]
    for factor in factors_of(rows):
        levels = list(dict.fromkeys(r[factor] for r in rows))   # in design order
        for level in levels:
            table.append({"factor": factor, "level": level,
                          **group_stats([r for r in rows if r[factor] == level])})
    return table


def _cell(value: object) -> str:
    if isinstance(value, float):
        return "–" if math.isnan(value) else f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"
    return str(value)


def summary_columns(table: list[dict[str, object]]) -> list[str]:
    """SUMMARY_COLUMNS, and FOLLOW_SUMMARY after them in a FOLLOW campaign."""
    return SUMMARY_COLUMNS + (FOLLOW_SUMMARY if table and FOLLOW_SUMMARY[0] in table[0] else [])


def to_markdown(table: list[dict[str, object]]) -> str:
    columns = summary_columns(table)
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for line in table:
        lines.append("| " + " | ".join(_cell(line[c]) for c in columns) + " |")
    return "\n".join(lines) + "\n"


def to_csv(table: list[dict[str, object]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, summary_columns(table), lineterminator="\n")
    w.writeheader()
    for line in table:
        w.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in line.items()})
    return buf.getvalue()


def plot_xte(rows: list[dict[str, str]], path: Path, title: str) -> None:
    """Box plots of XTE RMS and completion time, by guidance law within each sea state (headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == OK]
    seas = list(dict.fromkeys(r["sea_state"] for r in rows))
    laws = list(dict.fromkeys(r["guidance"] for r in rows))
    width = 0.8 / max(1, len(laws))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    panels = [("xte_rms_m", "XTE RMS (m)", ok),
              ("completion_time_s", "completion time (s)", [r for r in ok if r["completed"] == "true"])]
    for ax, (column, label, source) in zip(axes, panels):
        for j, law in enumerate(laws):
            data, positions = [], []
            for i, sea in enumerate(seas):
                values = [_float(r[column]) for r in source if r["guidance"] == law and r["sea_state"] == sea]
                values = [v for v in values if math.isfinite(v)]
                if values:
                    data.append(values)
                    positions.append(i + (j - (len(laws) - 1) / 2) * width)
            if data:
                box = ax.boxplot(data, positions=positions, widths=width * 0.85, patch_artist=True,
                                 manage_ticks=False)
                for patch in box["boxes"]:
                    patch.set_facecolor(colours[j % len(colours)])
                    patch.set_alpha(0.6)
            ax.plot([], [], "s", color=colours[j % len(colours)], alpha=0.6, label=law)
        ax.set_xticks(range(len(seas)), seas)
        ax.set_xlabel("sea state")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(title="guidance", loc="upper left")
    failed = len(rows) - len(ok)
    fig.suptitle(f"{title}: {len(rows)} runs" + (f", {failed} failed" if failed else ""))
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def write_summary(rows: list[dict[str, str]], directory: Path, title: str) -> str:
    """Write summary.csv, summary.md and the plot into DIR; return the markdown table."""
    directory = Path(directory)
    table = summarise(rows)
    md = to_markdown(table)
    atomic_write_text(directory / "summary.csv", to_csv(table))
    atomic_write_text(directory / "summary.md", f"# {title}\n\n{md}")
    if rows:
        plot_xte(rows, directory / PLOT_FILE, title)
    return md
