"""Per-task figures in the thesis's layout (figures 4.4-4.10).

Top row: learning curve (mean return of the last 40 training episodes, discounted for
RockSample) against environment steps; bottom row: mean policy entropy from ``progress.csv``.
Left column: full observations; right column: partial (or noisy) observations, where guided
runs go too. One line per algorithm: the mean over seeds, shaded with the bootstrapped 95%
confidence interval of that mean. Each seed's curve is linearly interpolated onto a common grid
of steps and is missing (not extrapolated) outside the steps it logged, so an unfinished run
contributes as far as it got.

Figures are drawn with matplotlib's object API on an Agg canvas (no pyplot, no global backend
switch), so that importing this module never changes a user's matplotlib state.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from guided_rl.analysis.runs import CURVES, RunSet
from guided_rl.analysis.stats import N_BOOT, bootstrap_curve

__all__ = [
    "GRID_POINTS",
    "curves_frame",
    "figure_slug",
    "plot_task",
    "plot_tasks",
    "task_curves",
    "task_grid",
]

GRID_POINTS = 200
"""Points of the common step grid per task."""

WARMUP = 0.1
"""Share of the steps whose learning curve may fall outside the y-axis: the early returns of
RockSample (-80 and below) would otherwise flatten the band where the algorithms part ways."""

# Fixed colours, so that an algorithm looks the same in every figure and every report.
_COLOURS = {
    "COPOS": "tab:blue",
    "COPOS-guided": "tab:red",
    "PPO": "tab:green",
    "SAC": "tab:purple",
    "SAC-guided": "tab:orange",
    "TRPO": "tab:brown",
}
_SPARE = ("tab:pink", "tab:gray", "tab:olive", "tab:cyan", "black")


def figure_slug(task: str) -> str:
    """File-name stem of a task's figure: ``RockSample(4,4)`` -> ``RockSample-4-4``.

    Parentheses, commas and slashes would break Markdown links and some file systems.
    """
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", task).strip("-") or "task"


def _colour(algorithm: str, spare: dict[str, str]) -> str:
    if algorithm in _COLOURS:
        return _COLOURS[algorithm]
    if algorithm not in spare:
        spare[algorithm] = _SPARE[len(spare) % len(_SPARE)]
    return spare[algorithm]


def _interpolate(step: np.ndarray, value: np.ndarray, grid: np.ndarray) -> np.ndarray:
    keep = np.isfinite(step) & np.isfinite(value)
    step, value = step[keep], value[keep]
    out = np.full(grid.shape, np.nan)
    if step.size == 0:
        return out
    order = np.argsort(step, kind="stable")
    step, value = step[order], value[order]
    inside = (grid >= step[0]) & (grid <= step[-1])
    out[inside] = np.interp(grid[inside], step, value)
    return out


def task_grid(runset: RunSet, task: str, grid_points: int = GRID_POINTS) -> np.ndarray:
    """The common step grid of one task's figure: ``grid_points`` from 0 to its runs' most
    steps."""
    runs = runset.runs[runset.runs["task"] == task]
    max_step = float(runs["steps"].max()) if len(runs) else 0.0
    return np.linspace(0.0, max(max_step, 1.0), grid_points)


#: the run set's frame -> the column of the curve it holds (from :data:`runs.CURVES`)
_CURVE_COLUMN = dict(CURVES.values())


def task_curves(
    runset: RunSet, task: str, grid: np.ndarray, source: str = "episodes"
) -> dict[tuple[str, str], tuple[np.ndarray, pd.DataFrame]]:
    """Per-seed curves of one task on ``grid``.

    Args:
        source: ``"episodes"`` for the learning curve (column ``curve``) or ``"progress"``
            for the entropy (column ``entropy``).

    Returns:
        ``(observability, algorithm) -> (curves, runs)``: a ``(seeds, grid)`` array (NaN where
        a seed has no value) and the matching rows of ``runset.runs``.
    """
    frame, column = getattr(runset, source), _CURVE_COLUMN[source]
    runs = runset.runs[runset.runs["task"] == task]
    if "curves" in runs:  # an earlier report's run has curves only where it stored them
        runs = runs[runs["curves"].astype(bool)]
    out = {}
    for (observability, algorithm), group in runs.groupby(
        ["observability", "algorithm"], sort=True
    ):
        group = group.sort_values(["seed", "path"])
        rows = []
        for run, taught in zip(group["run"], group["teacher_steps"], strict=True):
            data = frame[frame["run"] == run]
            # a student's steps come after its teacher's, which count in its budget
            steps = data["step"].to_numpy(float) + taught
            rows.append(_interpolate(steps, data[column].to_numpy(float), grid))
        out[(observability, algorithm)] = (np.vstack(rows), group)
    return out


def plot_task(
    runset: RunSet,
    task: str,
    out_dir: str | Path,
    n_boot: int = N_BOOT,
    seed: int = 0,
    grid_points: int = GRID_POINTS,
) -> list[Path]:
    """Draw one task's figure and save it as ``<slug>.png`` and ``<slug>.pdf`` in ``out_dir``.

    Returns the two paths. Deterministic for the same runs, ``n_boot`` and ``seed``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = runset.runs[runset.runs["task"] == task]
    metric = str(runs["metric"].iloc[0]) if len(runs) else "return"
    grid = task_grid(runset, task, grid_points)
    curves = {
        "episodes": task_curves(runset, task, grid, "episodes"),
        "progress": task_curves(runset, task, grid, "progress"),
    }

    fig = Figure(figsize=(11.0, 7.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex=True)
    right = sorted({o for o in runs["observability"] if o != "full"}) or ["partial"]
    titles = ["full observations", f"{' / '.join(right)} observations"]
    ylabels = {
        "episodes": (
            "mean discounted return, last 40 episodes"
            if metric == "discounted_return"
            else "mean return, last 40 episodes"
        ),
        "progress": "policy entropy",
    }
    spare: dict[str, str] = {}
    for row, source in enumerate(("episodes", "progress")):
        for col in range(2):
            ax = axes[row, col]
            drawn = 0
            bands: list[tuple[np.ndarray, np.ndarray]] = []
            for (observability, algorithm), (data, group) in curves[source].items():
                if (observability == "full") != (col == 0):
                    continue
                mean, low, high = bootstrap_curve(data, n_boot=n_boot, seed=seed)
                if not np.isfinite(mean).any():
                    continue
                unfinished = int((~group["finished"]).sum())
                label = f"{algorithm} ({len(group)} seed{'' if len(group) == 1 else 's'}"
                label += f", {unfinished} unfinished)" if unfinished else ")"
                colour = _colour(algorithm, spare)
                ax.plot(grid, mean, color=colour, label=label, linewidth=1.4)
                ax.fill_between(grid, low, high, color=colour, alpha=0.25, linewidth=0)
                bands.append((np.fmin(low, mean), np.fmax(high, mean)))
                drawn += 1
            if source == "episodes" and bands:
                _clip_warmup(ax, grid, bands)
            if drawn:
                ax.legend(fontsize=8, loc="best")
            else:
                ax.text(
                    0.5,
                    0.5,
                    "no runs",
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                    color="gray",
                )
            if row == 0:
                ax.set_title(titles[col])
            else:
                ax.set_xlabel("environment steps")
            if col == 0:
                ax.set_ylabel(ylabels[source])
            ax.grid(True, alpha=0.3)
    fig.suptitle(
        f"{task}: learning curve (top) and entropy (bottom), "
        f"mean over seeds with bootstrapped 95% CI"
    )
    fig.tight_layout()
    stem = out_dir / figure_slug(task)
    png, pdf = stem.with_suffix(".png"), stem.with_suffix(".pdf")
    # Without these, PNG/PDF embed the creation time and two identical reports would differ.
    fig.savefig(png, dpi=110, metadata={"Software": None})
    fig.savefig(pdf, metadata={"CreationDate": None, "ModDate": None})
    return [png, pdf]


def warmup_limits(
    grid: np.ndarray, bands: list[tuple[np.ndarray, np.ndarray]], warmup: float = WARMUP
) -> tuple[float, float] | None:
    """y-limits that show every band after the first ``warmup`` share of the steps, or
    ``None`` when the warm-up would not flatten them (the bands after it span more than half
    of the whole range)."""
    late = grid >= warmup * grid[-1]
    lows = np.concatenate([low[late] for low, _ in bands])
    highs = np.concatenate([high[late] for _, high in bands])
    if not (np.isfinite(lows).any() and np.isfinite(highs).any()):
        return None
    low, high = float(np.nanmin(lows)), float(np.nanmax(highs))
    pad = 0.05 * max(high - low, 1e-9)
    low, high = low - pad, high + pad
    every_low = np.nanmin(np.concatenate([b[0] for b in bands]))
    every_high = np.nanmax(np.concatenate([b[1] for b in bands]))
    if high - low > 0.5 * (every_high - every_low):
        return None
    return low, high


def _clip_warmup(ax, grid: np.ndarray, bands: list[tuple[np.ndarray, np.ndarray]]) -> None:
    limits = warmup_limits(grid, bands)
    if limits is None:
        return
    ax.set_ylim(*limits)
    ax.text(
        0.01,
        0.01,
        f"y-axis fits the curves after the first {WARMUP:.0%} of steps",
        transform=ax.transAxes,
        fontsize=7,
        color="gray",
    )


def curves_frame(runset: RunSet, paths: dict[int, str]) -> pd.DataFrame:
    """Every run's curves as its report's figures draw them, to travel with its ``runs.csv``
    (as ``curves.csv``): one row per run and curve (``learning``, ``entropy``) with the run's
    ``path`` in runs.csv (``paths``: run -> path), ``grid_end`` and the values at the grid's
    :data:`GRID_POINTS` points ``v0``, ``v1``, ... from 0 to ``grid_end`` (empty where the run
    has none). A later report with the same grid draws them exactly; another grid
    interpolates between them (:func:`guided_rl.analysis.runs.add_earlier_runs`)."""
    rows = []
    for task in sorted(runset.runs["task"].unique()):
        grid = task_grid(runset, task)
        for curve, (source, _) in CURVES.items():
            for data, group in task_curves(runset, task, grid, source).values():
                for values, run in zip(data, group["run"], strict=True):
                    if np.isfinite(values).any():
                        row = {"path": paths[int(run)], "curve": curve, "grid_end": grid[-1]}
                        rows.append(row | {f"v{i}": v for i, v in enumerate(values)})
    columns = ["path", "curve", "grid_end", *(f"v{i}" for i in range(GRID_POINTS))]
    return pd.DataFrame(rows, columns=columns)


def plot_tasks(
    runset: RunSet, out_dir: str | Path, n_boot: int = N_BOOT, seed: int = 0
) -> dict[str, list[Path]]:
    """One figure per task of ``runset`` (see :func:`plot_task`); task -> its two files."""
    return {
        task: plot_task(runset, task, out_dir, n_boot=n_boot, seed=seed)
        for task in sorted(runset.runs["task"].unique())
    }
