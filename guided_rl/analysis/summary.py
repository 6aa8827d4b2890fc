"""``docs/results/summary.csv``: the machine-readable record of every cell we have measured.

One row per (task, observability, algorithm, variant), merged across experiments: a new report
replaces the rows of its own cells and keeps every other row. ``variant`` is ``preset`` for runs
made with the presets' defaults (checked against the presets) and a short name for anything else.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from guided_rl.analysis.runs import load_thesis_results, refuse_a_seed_in_two_sources
from guided_rl.analysis.stats import mean_se, thesis_comparison

# what summary_rows reads of a run table (a report's runs.csv holds more)
SUMMARY_INPUT_COLUMNS = (
    "task",
    "algorithm",
    "observability",
    "seed",
    "finished",
    "steps",
    "last40",
)

SUMMARY_COLUMNS = [
    "task",
    "observability",
    "algorithm",
    "variant",
    "seeds",
    "steps",
    "mean",
    "se",
    "thesis_mean",
    "thesis_se",
    "values",
]
_KEY = ["task", "observability", "algorithm", "variant"]
# Fields of a run config that change how a run is logged or saved, not what it learns.
_BOOKKEEPING = (
    "progress_bar",
    "tensorboard",
    "progress_interval",
    "checkpoint_interval",
    "eval_interval",
    "eval_episodes",
)


def check_variant_name(variant: str) -> None:
    """A variant is a short name without spaces or commas (it is a CSV field and a label)."""
    if not variant or any(c in variant for c in " ,\n\t"):
        raise ValueError(
            f"--variant must be a short name without spaces or commas, got {variant!r}"
        )


def preset_mismatch(config: dict) -> str | None:
    """``None`` if some preset makes exactly this run (same task, algorithm, regime, seed and
    budget; every field that changes what is learned equal), else what differs."""
    from guided_rl.experiments.config import TrainConfig
    from guided_rl.experiments.presets import PRESETS

    style = _style_mismatch(config)
    if style:
        return style
    config = {k: v for k, v in config.items() if k != "_meta"}
    run = TrainConfig.from_dict(config)
    closest: list[str] | None = None
    for preset in PRESETS.values():
        if run.task not in preset.budgets:
            continue
        try:
            candidates = preset.runs(
                seeds=1,
                seed_start=run.seed,
                tasks=[run.task],
                algos=[run.algo],
                regimes=[run.regime],
            )
        except ValueError:
            continue
        for candidate in candidates:
            diff = [d for d in candidate.differences(run) if d not in _BOOKKEEPING]
            if not diff:
                return None
            if closest is None or len(diff) < len(closest):
                mine, theirs = run.to_dict(), candidate.to_dict()
                closest = [f"{d}={mine[d]!r} (preset {theirs[d]!r})" for d in diff]
    return (
        "no preset has this task, algorithm and regime" if closest is None else ", ".join(closest)
    )


def _style_mismatch(config: dict) -> str | None:
    """What differs when the class a run trained with (``_meta.baseline_style``, recorded by
    ``grl train``) is not the one its settings give now: a default style that changed since
    the run (RecurrentPPO's became ``baselines`` in session 24) makes another algorithm of the
    same settings. ``None`` for a run that recorded no style (a config of its own, an older run)."""
    from guided_rl.experiments.algorithms import ALGORITHMS, baseline_style

    meta = config.get("_meta") or {}
    if "baseline_style" not in meta or config.get("algo") not in ALGORITHMS:
        return None
    now = baseline_style(config["algo"], config.get("algo_kwargs") or {})
    if meta["baseline_style"] == now:
        return None
    return f"baseline_style={meta['baseline_style']!r} (preset {now!r})"


def parse_variants(items: list[str] | str) -> dict[str, str]:
    """``["sb3"]`` -> ``{"": "sb3"}``; ``["COPOS=safe-revert", "TRPO=sb3"]`` -> per algorithm
    (as spelled in the thesis's tables); ``""`` is the default for the algorithms not named."""
    variants: dict[str, str] = {}
    for item in [items] if isinstance(items, str) else items:
        algorithm, sep, name = item.rpartition("=")
        check_variant_name(name)
        variants[algorithm if sep else ""] = name
    return variants


def variant_of(variants: dict[str, str], algorithm: str) -> str | None:
    """The variant :func:`parse_variants`'s mapping gives an algorithm's cells (``None``: none)."""
    return variants.get(algorithm, variants.get(""))


def summary_rows(runs: pd.DataFrame, variant: str | dict[str, str]) -> pd.DataFrame:
    """Summary rows of the *finished* runs of a run table (``runs.csv`` or a report's runs):
    one per (task, observability, algorithm), named ``variant`` (or ``variant[algorithm]``,
    ``variant[""]`` for the rest)."""
    variants = parse_variants(variant) if isinstance(variant, str) else dict(variant)
    for name in variants.values():
        check_variant_name(name)
    finished = runs[runs["finished"].astype(bool)]
    if "source" in finished:  # a cell combined from several runs.csv
        refuse_a_seed_in_two_sources(finished)
    thesis = load_thesis_results()
    ref = {(r.task, r.observability, r.algorithm): r for r in thesis.itertuples()}
    rows = []
    for (task, observability, algorithm), group in finished.groupby(
        ["task", "observability", "algorithm"], sort=True
    ):
        group = group.sort_values("seed")
        values = group["last40"].to_numpy(float)
        mean, se, n = mean_se(values)
        theirs = ref.get((task, observability, algorithm))
        name = variant_of(variants, algorithm)
        if name is None:
            raise ValueError(f"no --variant names the {algorithm} cells")
        rows.append(
            {
                "task": task,
                "observability": observability,
                "algorithm": algorithm,
                "variant": name,
                "seeds": n,
                "steps": int(group["steps"].min()),
                "mean": mean,
                "se": se,
                "thesis_mean": theirs.mean if theirs is not None else np.nan,
                "thesis_se": theirs.se if theirs is not None else np.nan,
                "values": " ".join(f"{v:.6g}" for v in values),
            }
        )
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def read_summary(path: str | Path) -> pd.DataFrame:
    """A ``summary.csv`` as written by :func:`merge_summary`; a clear error for anything else."""
    path = Path(path)
    try:
        # variant as text: a file whose variants all look numeric ("2") must still match them
        table = pd.read_csv(
            path, dtype={"values": str, "variant": str}, keep_default_na=False, na_values=[""]
        )
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise ValueError(f"cannot read {path}: {err}") from None
    missing = [c for c in SUMMARY_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"{path} is not a summary (lacks {', '.join(missing)})")
    return table


def merged_summary(path: str | Path, rows: pd.DataFrame) -> pd.DataFrame:
    """The summary at ``path`` (if any) with ``rows`` merged in, not written: rows of the same
    cell and variant are replaced, all others kept; sorted by task, observability, algorithm,
    variant. A file that is not a summary is a clear error (:func:`read_summary`)."""
    path = Path(path)
    if path.exists():
        old = read_summary(path)
        keys = set(map(tuple, rows[_KEY].itertuples(index=False)))
        keep = [tuple(r) not in keys for r in old[_KEY].itertuples(index=False)]
        merged = pd.concat([old[keep][SUMMARY_COLUMNS], rows], ignore_index=True)
    else:
        merged = rows
    return merged.sort_values(_KEY, kind="stable").reset_index(drop=True)


def write_summary(path: str | Path, table: pd.DataFrame) -> None:
    """Write a table of :func:`merged_summary` to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)


def merge_summary(path: str | Path, rows: pd.DataFrame) -> pd.DataFrame:
    """Write ``rows`` into the summary at ``path`` (:func:`merged_summary`); the merged table."""
    merged = merged_summary(path, rows)
    write_summary(path, merged)
    return merged


COMPARE_COLUMNS = [
    "task",
    "observability",
    "algorithm",
    "variant",
    "seeds",
    "mean",
    "se",
    "thesis_mean",
    "thesis_se",
    "thesis_seeds",
    "thesis_z",
    "welch_t",
    "welch_df",
    "welch_p",
    "verdict",
    "seeds_to_resolve",
]


def against_thesis(summary: pd.DataFrame) -> pd.DataFrame:
    """Every cell of a summary that the thesis also has, tested against the thesis's cell.

    ``thesis_z``: our mean minus the thesis's in the thesis's seed standard deviations (its SE
    times the square root of its seeds). ``welch_t``/``welch_df``/``welch_p``: Welch's t-test of
    the two means from their mean, SE and seeds (NaN below two seeds of ours). ``verdict``:
    ``below`` / ``above`` for p < 0.05, ``n.s.`` otherwise, ``1 seed`` without a test, with
    "(our seeds all equal)" added where our SE is 0 (the test then takes our mean as exact).
    ``seeds_to_resolve``: how many seeds of ours would detect the present gap (5% level, 80%
    power) if our seeds spread as the thesis's do (:func:`~guided_rl.analysis.stats.seeds_to_resolve`);
    ``inf`` where the thesis's own SE is too large for any number of ours.
    """
    thesis = load_thesis_results()
    seeds = {(r.task, r.observability, r.algorithm): int(r.seeds) for r in thesis.itertuples()}
    rows = []
    for row in summary.itertuples(index=False):
        n_thesis = seeds.get((row.task, row.observability, row.algorithm))
        if n_thesis is None or not np.isfinite(row.thesis_mean):
            continue
        numbers = thesis_comparison(
            row.mean, row.se, int(row.seeds), row.thesis_mean, row.thesis_se, n_thesis
        )
        rows.append(
            {
                "task": row.task,
                "observability": row.observability,
                "algorithm": row.algorithm,
                "variant": row.variant,
                "seeds": int(row.seeds),
                "mean": row.mean,
                "se": row.se,
                "thesis_mean": row.thesis_mean,
                "thesis_se": row.thesis_se,
                "thesis_seeds": n_thesis,
                **numbers,
                "verdict": verdict(numbers, row.se, int(row.seeds)),
            }
        )
    return pd.DataFrame(rows, columns=COMPARE_COLUMNS)


def verdict(numbers: dict[str, float], se: float, seeds: int) -> str:
    """``below`` / ``above`` the thesis for Welch's p < 0.05, ``n.s.`` otherwise, ``1 seed``
    without a test; "(our seeds all equal)" added where our SE is 0, since the test then
    takes our mean as exact and the next seed could differ."""
    p, t = numbers["welch_p"], numbers["welch_t"]
    if not np.isfinite(p):
        return "1 seed" if seeds < 2 else "no test"
    text = "n.s." if p >= 0.05 else ("below" if t < 0 else "above")
    return text + (" (our seeds all equal)" if se == 0 and p < 0.05 else "")


def dash(x: float, fmt: str) -> str:
    """``x`` formatted with ``fmt``, or ``—`` where it is not a finite number."""
    return format(x, fmt) if np.isfinite(x) else "—"


def seeds_text(n: float) -> str:
    """A ``seeds_to_resolve`` value as a table shows it: ``—``, ``none can`` or the number."""
    if np.isnan(n):
        return "—"
    return "none can" if np.isinf(n) else f"{int(n)}"


def against_thesis_markdown(table: pd.DataFrame) -> str:
    """:func:`against_thesis` as a Markdown table (one line per cell)."""
    lines = [
        "| task | obs. | algorithm | variant | ours (seeds) | thesis | in thesis SDs | p | verdict "
        "| seeds to resolve |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.itertuples(index=False):
        ours = f"{r.mean:.2f}" + (f" ± {r.se:.2f}" if np.isfinite(r.se) else "")
        lines.append(
            f"| {r.task} | {r.observability} | {r.algorithm} | {r.variant} | {ours} ({r.seeds}) "
            f"| {r.thesis_mean:.2f} ± {r.thesis_se:.2f} | {dash(r.thesis_z, '+.2f')} "
            f"| {dash(r.welch_p, '.3g')} | {r.verdict} | {seeds_text(r.seeds_to_resolve)} |"
        )
    return "\n".join(lines) + "\n"
