"""``grl report``: tables, figures and aggregate statistics of run folders, as Markdown.

:func:`build_report` is the whole API; the CLI wires ``grl report RUNS... --out DIR
[--n-boot N] [--seed S]`` to it. See ``docs/report.md`` for what is written and the formulas.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from guided_rl.analysis.plots import curves_frame, plot_tasks
from guided_rl.analysis.runs import (
    CURVES_FILE,
    EARLIER_SEPARATOR,
    LAST_N,
    POLICIES,
    RunSet,
    add_earlier_runs,
    earliest_source,
    load_runs,
    load_thesis_results,
)
from guided_rl.analysis.stats import (
    N_BOOT,
    escape_count_p,
    holm,
    mann_whitney_p,
    mean_se,
    minmax_normalise,
    probability_of_improvement,
    stratified_iqm,
    stratified_probability_of_improvement,
    thesis_comparison,
    two_point_reading,
    welch_test,
)
from guided_rl.analysis.summary import (
    dash,
    merged_summary,
    parse_variants,
    preset_mismatch,
    seeds_text,
    summary_rows,
    variant_of,
    verdict,
    write_summary,
)
from guided_rl.envs.registry import TASKS
from guided_rl.experiments.algorithms import ALGORITHMS, algorithm_label
from guided_rl.methods import BASELINE_METHOD, REGIMES
from guided_rl.suggest import did_you_mean

__all__ = [
    "against_partial_frame",
    "aggregate_frame",
    "between_methods_frame",
    "build_report",
    "normalised_scores",
    "thesis_ranges",
    "played_frame",
    "table_frame",
]

OBSERVABILITIES = ("full", "partial", "noisy")


class Normalisation(NamedTuple):
    """One ``--normalise`` choice: its name in ``aggregate.csv`` and its text in report.md."""

    column: str
    text: str


NORMALISATIONS = {
    "runs": Normalisation(
        "minmax_per_task",
        "min-max per task over every run of that task (all algorithms and regimes): "
        "(x - min) / (max - min), 0.5 when all runs of the task score the same",
    ),
    "thesis": Normalisation(
        "thesis_range_per_task",
        "per task against the thesis's published cells of that task (every algorithm and "
        "observability): (x - lowest) / (highest - lowest), so 0 is the thesis's worst cell "
        "and 1 its best, whichever runs the report holds",
    ),
}
"""``--normalise`` choices: how scores are put on one scale to pool tasks (never the tables)."""

TABLE_COLUMNS = [
    "task",
    "algorithm",
    "observability",
    "metric",
    "mean",
    "se",
    "n_seeds",
    "thesis_mean",
    "thesis_se",
    "thesis_seeds",
    "n_runs",
    "n_unfinished",
    "thesis_z",
    "welch_t",
    "welch_df",
    "welch_p",
    "seeds_to_resolve",
]
AGAINST_PARTIAL_COLUMNS = [
    "task", "algorithm", "method", "against", "seeds", "partial_seeds", "mean", "partial_mean",
    "difference", "p_improvement", "mann_whitney_p", "holm_p", "welch_p", "verdict",
    "task_holm_p", "task_verdict",
]  # fmt: skip
BETWEEN_METHODS_COLUMNS = [
    "task", "algorithm", "method", "other", "seeds", "other_seeds", "mean", "other_mean",
    "difference", "p_improvement", "mann_whitney_p", "holm_p", "welch_p", "verdict",
    "task_holm_p", "task_verdict",
]  # fmt: skip

AGGREGATE_COLUMNS = [
    "statistic",
    "algorithm",
    "regime",
    "estimate",
    "ci_low",
    "ci_high",
    "n_tasks",
    "n_runs",
    "tasks",
    "normalisation",
]


def _observability_order(values) -> list[str]:
    known = [o for o in OBSERVABILITIES if o in set(values)]
    return known + sorted(set(values) - set(OBSERVABILITIES))


def table_frame(runset: RunSet) -> pd.DataFrame:
    """One row per (task, algorithm, observability) of the runs, beside the thesis's cell.

    ``mean``/``se``/``n_seeds`` are over the runs' per-seed last-40 means (runs without any
    episode have none and are left out); ``n_runs`` counts every run and ``n_unfinished`` the
    runs without ``summary.json``. Thesis cells of the same tasks without runs of ours are
    included with NaN means, so that missing experiments show.

    Against the thesis's cell: ``thesis_z`` is our mean minus the thesis's in units of the
    thesis's seed standard deviation (its SE times the square root of its seeds), defined for
    one seed of ours too; ``welch_t``, ``welch_df``, ``welch_p`` are Welch's t-test of the two
    means (:func:`~guided_rl.analysis.stats.welch_test`), NaN below two seeds of ours;
    ``seeds_to_resolve`` the seeds of ours that would detect the gap with 80% power if they
    spread as the thesis's (:func:`~guided_rl.analysis.stats.seeds_to_resolve`).
    """
    runs = runset.runs
    thesis = load_thesis_results()
    thesis = thesis[thesis["task"].isin(runs["task"].unique())]
    ours = {}
    for key, group in runs.groupby(["task", "algorithm", "observability"], sort=True):
        mean, se, n = mean_se(group["last40"].to_numpy(float))
        ours[key] = {
            "metric": group["metric"].iloc[0],
            "mean": mean,
            "se": se,
            "n_seeds": n,
            "n_runs": len(group),
            "n_unfinished": int((~group["finished"]).sum()),
        }
    theirs = {(r.task, r.algorithm, r.observability): r for r in thesis.itertuples()}
    rows = []
    for key in sorted(set(ours) | set(theirs)):
        task, algorithm, observability = key
        mine, ref = ours.get(key), theirs.get(key)
        rows.append(
            {
                "task": task,
                "algorithm": algorithm,
                "observability": observability,
                "metric": mine["metric"] if mine else ref.metric,
                "mean": mine["mean"] if mine else math.nan,
                "se": mine["se"] if mine else math.nan,
                "n_seeds": mine["n_seeds"] if mine else 0,
                "thesis_mean": ref.mean if ref is not None else math.nan,
                "thesis_se": ref.se if ref is not None else math.nan,
                "thesis_seeds": int(ref.seeds) if ref is not None else 0,
                "n_runs": mine["n_runs"] if mine else 0,
                "n_unfinished": mine["n_unfinished"] if mine else 0,
            }
        )
        rows[-1].update(_against_thesis(rows[-1]))
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def _against_thesis(row: dict) -> dict[str, float]:
    """The comparison numbers of one table row (see :func:`table_frame`)."""
    return thesis_comparison(
        row["mean"], row["se"], row["n_seeds"], row["thesis_mean"], row["thesis_se"],
        row["thesis_seeds"],
    )  # fmt: skip


def thesis_ranges(tasks) -> dict[str, tuple[float, float]]:
    """``{task: (lowest, highest)}`` of the thesis's published cell means on each of
    ``tasks`` (thesis naming), for ``--normalise thesis``.

    Raises:
        ValueError: a task has no cell in the thesis (the message names it).
    """
    thesis = load_thesis_results()
    missing = sorted(set(tasks) - set(thesis["task"]))
    if missing:
        raise ValueError(
            f"--normalise thesis: the thesis published no cell of {', '.join(missing)}; "
            "use --normalise runs (min-max over the report's runs)"
        )
    means = thesis.groupby("task")["mean"]
    return {task: (float(means.min()[task]), float(means.max()[task])) for task in tasks}


def normalised_scores(runset: RunSet, normalise: str = "runs") -> pd.DataFrame:
    """``runset.runs`` plus ``score``: each run's last-40 mean normalised per task, by the
    ``normalise`` rule of :data:`NORMALISATIONS` (``runs``: min-max over the report's runs of
    the task; ``thesis``: against the range of the thesis's cells, see :func:`thesis_ranges`)."""
    runs = runset.runs.copy()
    runs["score"] = np.nan
    ranges = thesis_ranges(runs["task"].unique()) if normalise == "thesis" else {}
    for task, group in runs.groupby("task", sort=True):
        values = group["last40"].to_numpy(float)
        finite = values[np.isfinite(values)]
        if finite.size:
            low, high = ranges.get(task) or (finite.min(), finite.max())
            runs.loc[group.index, "score"] = minmax_normalise(values, low, high)
    return runs


def _by_task(group: pd.DataFrame) -> dict[str, np.ndarray]:
    """Scores per task, by seed: the bootstrap draws the same seeds whatever order the runs
    were found in (folders, or an earlier report's runs.csv)."""
    return {
        task: g.sort_values("seed", kind="stable")["score"].to_numpy(float)
        for task, g in group.groupby("task", sort=True)
    }


def aggregate_frame(
    runset: RunSet,
    n_boot: int = N_BOOT,
    seed: int = 0,
    reference: str | None = None,
    normalise: str = "runs",
) -> pd.DataFrame:
    """IQM per (algorithm, regime) and probability of improvement of each method over partial.

    Rows with ``statistic == "iqm"``: the IQM of the normalised per-seed scores pooled over the
    tasks the group has runs on, with a stratified-bootstrap 95% CI. Rows with ``statistic ==
    "probability_of_improvement"`` (regime ``guided>partial``, ...): P(method > partial),
    averaged over the tasks where the algorithm has both, with a stratified-bootstrap 95% CI;
    with ``reference`` (an algorithm, e.g. ``copos``) also every other algorithm's partial
    runs and methods over the reference's partial runs (regime ``partial>COPOS partial``).
    ``normalise`` (a key of :data:`NORMALISATIONS`) puts the tasks' scores on one scale for
    the IQM; the probability of improvement is rank-based and does not depend on it.
    """
    runs = normalised_scores(runset, normalise)
    runs = runs[np.isfinite(runs["score"].to_numpy(float))]
    rows = []
    groups = dict(list(runs.groupby(["algo", "regime"], sort=True)))
    # Rows by algorithm, then full, partial, guided: the order of the thesis's tables.
    order = sorted(groups, key=lambda k: (k[0], REGIMES.index(k[1])))
    for algo, regime in order:
        group = groups[(algo, regime)]
        scores = _by_task(group)
        estimate, low, high = stratified_iqm(scores, n_boot=n_boot, seed=seed)
        rows.append(
            {
                "statistic": "iqm",
                "algorithm": group["algorithm"].iloc[0],
                "regime": regime,
                "estimate": estimate,
                "ci_low": low,
                "ci_high": high,
                "n_tasks": len(scores),
                "n_runs": len(group),
                "tasks": ";".join(scores),
                "normalisation": NORMALISATIONS[normalise].column,
            }
        )
    # Every method that trains for a partial test against the partial baseline ("which
    # method, when"): guided>partial first, as in the thesis.
    for algo, regime, method, partial, against in _contenders(runs, reference):
        estimate, low, high, tasks = stratified_probability_of_improvement(
            _by_task(method), _by_task(partial), n_boot=n_boot, seed=seed
        )
        if not tasks:
            continue
        used = pd.concat([method, partial])
        rows.append(
            {
                "statistic": "probability_of_improvement",
                "algorithm": algorithm_label(algo),
                "regime": f"{regime}>{against}",
                "estimate": estimate,
                "ci_low": low,
                "ci_high": high,
                "n_tasks": len(tasks),
                "n_runs": int(used["task"].isin(tasks).sum()),
                "tasks": ";".join(tasks),
                "normalisation": "none (rank-based)",
            }
        )
    return pd.DataFrame(rows, columns=AGGREGATE_COLUMNS)


def _finished_scores(runset: RunSet, score: str = "last40") -> pd.DataFrame:
    """The finished runs with a ``score`` (a column of the run set): a test compares final
    scores."""
    runs = runset.runs[runset.runs["finished"].astype(bool)]
    return runs[np.isfinite(runs[score].to_numpy(float))]


def _contending_methods(runs: pd.DataFrame, algo: str) -> list[str]:
    """The methods of ``algo`` in ``runs`` that train for a partial test, in registry order
    (guided first, as in the thesis)."""
    present = set(runs.loc[runs["algo"] == algo, "regime"])
    return [r for r in REGIMES if r not in ("full", BASELINE_METHOD) and r in present]


def _contenders(runs: pd.DataFrame, reference: str | None = None):
    """``(algo, method, its runs, the partial runs it faces, their name)`` for every method
    that trains for a partial test (guided first, as in the thesis) and has the same
    algorithm's partial runs to face (named ``partial``); then, with ``reference`` (an
    algorithm), every other algorithm's partial runs and methods against the reference's
    partial runs (named ``COPOS partial``): one baseline for algorithms beyond the thesis, such
    as RecurrentPPO's learned memory against COPOS's fixed window."""

    def cell(algo: str, regime: str) -> pd.DataFrame:
        return runs[(runs["algo"] == algo) & (runs["regime"] == regime)]

    for algo in sorted(runs["algo"].unique()):
        partial = cell(algo, BASELINE_METHOD)
        for regime in _contending_methods(runs, algo) if not partial.empty else []:
            yield algo, regime, cell(algo, regime), partial, BASELINE_METHOD
    if reference is None:
        return
    baseline = cell(reference, BASELINE_METHOD)
    name = f"{algorithm_label(reference)} {BASELINE_METHOD}"
    for algo in sorted(set(runs["algo"].unique()) - {reference}) if not baseline.empty else []:
        present = set(runs.loc[runs["algo"] == algo, "regime"])
        mine = [BASELINE_METHOD] if BASELINE_METHOD in present else []
        for regime in mine + _contending_methods(runs, algo):
            yield algo, regime, cell(algo, regime), baseline, name


def _test_row(x: np.ndarray, y: np.ndarray) -> dict:
    """Seeds, means, difference, P(X > Y), Mann-Whitney p and Welch's p of ``x`` against
    ``y`` (the ``other`` side's columns are renamed by the caller)."""
    (mx, sx, nx), (my, sy, ny) = mean_se(x), mean_se(y)
    return {
        "seeds": nx,
        "other_seeds": ny,
        "mean": mx,
        "other_mean": my,
        "difference": mx - my,
        "p_improvement": probability_of_improvement(x, y),
        "mann_whitney_p": mann_whitney_p(x, y),
        "welch_p": welch_test(mx, sx, nx, my, sy, ny)[2],
    }


def _verdicts(table: pd.DataFrame, adjusted: pd.Series, alpha: float) -> np.ndarray:
    """``above`` / ``below`` where the ``adjusted`` p is under ``alpha``, else ``n.s.``."""
    direction = np.where(table["difference"] > 0, "above", "below")
    return np.where(adjusted < alpha, direction, "n.s.")


def _with_holm(rows: list[dict], columns: list[str], alpha: float) -> pd.DataFrame:
    """``rows`` as a table whose Mann-Whitney p values are Holm-adjusted twice: over the whole
    table (``holm_p``, ``verdict``: every question the report asks is one family) and over
    each task's rows alone (``task_holm_p``, ``task_verdict``: "which method on this task" as
    its own question, the family of a one-task report). Verdicts are ``above`` / ``below``
    where the adjusted p is under ``alpha``."""
    table = pd.DataFrame(rows, columns=columns)
    if len(table):
        table["holm_p"] = holm(table["mann_whitney_p"].to_numpy(float))
        table["verdict"] = _verdicts(table, table["holm_p"], alpha)
        table["task_holm_p"] = table.groupby("task")["mann_whitney_p"].transform(
            lambda p: holm(p.to_numpy(float))
        )
        table["task_verdict"] = _verdicts(table, table["task_holm_p"], alpha)
    return table


def _scores(cell: pd.DataFrame, task: str, score: str = "last40") -> np.ndarray:
    """The ``score`` (last-40 unless told) of one cell's runs on ``task``."""
    return cell.loc[cell["task"] == task, score].to_numpy(float)


def against_partial_frame(
    runset: RunSet, alpha: float = 0.05, reference: str | None = None
) -> pd.DataFrame:
    """Every method against the same algorithm's partial runs, task by task, with tests; with
    ``reference`` (an algorithm) also every other algorithm's partial runs and methods against
    the reference's partial runs (``against`` names the runs faced: ``partial``, or e.g.
    ``COPOS partial``).

    One row per (task, algorithm, method, against) where both have finished runs: seeds,
    means, their difference, P(X > Y), the two-sided Mann-Whitney p (:func:`mann_whitney_p`),
    that p Holm-adjusted over every row of the table (the family of this report's
    comparisons), Welch's p, and ``verdict``: ``above`` / ``below`` where the adjusted p is
    under ``alpha``, else ``n.s.``. Unfinished runs are left out: a test compares final scores."""
    return _with_holm(_against_partial_rows(runset, reference), AGAINST_PARTIAL_COLUMNS, alpha)


def _against_partial_rows(
    runset: RunSet, reference: str | None, score: str = "last40"
) -> list[dict]:
    """The rows of :func:`against_partial_frame` before Holm, on the runs' ``score``."""
    runs = _finished_scores(runset, score)
    rows = []
    for algo, regime, method, partial, against in _contenders(runs, reference):
        for task in sorted(set(method["task"]) & set(partial["task"])):
            row = _test_row(_scores(method, task, score), _scores(partial, task, score))
            row["partial_seeds"] = row.pop("other_seeds")
            row["partial_mean"] = row.pop("other_mean")
            rows.append(
                {"task": task, "algorithm": algorithm_label(algo), "method": regime,
                 "against": against, **row}
            )  # fmt: skip
    return rows


def played_frame(runset: RunSet, alpha: float = 0.05, reference: str | None = None) -> pd.DataFrame:
    """The tests of :func:`against_partial_frame` on the final policy played with ``grl
    eval`` (``played_deterministic``, ``played_stochastic``) instead of the last-40 score:
    one row per policy and comparison, for the finished runs that were played, Holm-adjusted
    over both policies' rows together (one family: the same question asked twice)."""
    rows = [
        {"policy": policy, **row}
        for policy in POLICIES
        for row in _against_partial_rows(runset, reference, f"played_{policy}")
    ]
    return _with_holm(rows, ["policy", *AGAINST_PARTIAL_COLUMNS], alpha)


def between_methods_frame(runset: RunSet, alpha: float = 0.05) -> pd.DataFrame:
    """Every two methods of one algorithm against each other, task by task, with tests.

    The methods that train for a partial test other than partial itself (guided, asymmetric,
    ..., distill), each pair once in registry order (``method`` the earlier, ``other`` the
    later), on each task where both have finished runs: the columns of
    :func:`against_partial_frame`, Holm-adjusted over this table, a family of its own.
    ``above`` means ``method`` scores higher than ``other``."""
    runs = _finished_scores(runset)
    rows = []
    for algo in sorted(runs["algo"].unique()):
        of_algo = runs[runs["algo"] == algo]
        cells = {m: of_algo[of_algo["regime"] == m] for m in _contending_methods(runs, algo)}
        methods = list(cells)
        for i, method in enumerate(methods):
            for other in methods[i + 1 :]:
                for task in sorted(set(cells[method]["task"]) & set(cells[other]["task"])):
                    row = _test_row(_scores(cells[method], task), _scores(cells[other], task))
                    rows.append(
                        {"task": task, "algorithm": algorithm_label(algo), "method": method,
                         "other": other, **row}
                    )  # fmt: skip
    return _with_holm(rows, BETWEEN_METHODS_COLUMNS, alpha)


def _test_cells(r, per_task: bool) -> str:
    """The Markdown cells of one test row (:func:`_test_row` with Holm and verdict), from
    P(X > Y) to the verdict; ``per_task``: the task family's Holm p and verdict too."""
    cells = (
        f"{r.p_improvement:.2f} | {dash(r.mann_whitney_p, '.3g')} | {dash(r.holm_p, '.3g')} | "
        f"{dash(r.welch_p, '.3g')} | {r.verdict} |"
    )
    return cells + (f" {dash(r.task_holm_p, '.3g')} | {r.task_verdict} |" if per_task else "")


def _families(table: pd.DataFrame) -> tuple[bool, str, str, str]:
    """Whether ``table`` spans several tasks (then each test is also adjusted within its
    task's family), the sentence that says so, and the extra header and rule cells."""
    if table["task"].nunique() < 2:
        return False, "", "", ""
    sizes = ", ".join(f"{task} {n}" for task, n in table["task"].value_counts(sort=False).items())
    sentence = (
        " The last two columns adjust within each task instead, the family a one-task report "
        f"uses ({sizes} comparisons): read them where each task is its own question."
    )
    return True, sentence, " Holm p (task) | verdict (task) |", "---|---|"


def _against_partial_section(table: pd.DataFrame) -> list[str]:
    if table.empty:
        return []
    per_task, sentence, header, rule = _families(table)
    lines = [
        "### Each method against partial, task by task",
        "",
        (
            "A method's finished seeds against the same algorithm's partial seeds on one task"
            + _reference_clause(table)
            + ": "
            "the means, P(X > Y), the two-sided Mann-Whitney U test (exact; with tied scores "
            "the exact permutation test given the ties, docs/report.md), its p Holm-adjusted "
            "over all "
            f"{len(table)} comparison(s) of this table, and Welch's t-test. Verdict: the "
            "adjusted p below 0.05. With 5 seeds against 5 the smallest Mann-Whitney p is "
            "2/252 = 0.008; with 3 against 3, 0.1: fewer seeds can never be significant." + sentence
        ),
        "",
        "| Task | Algorithm | method | mean (seeds) | partial (seeds) | P(X > Y) | "
        "Mann-Whitney p | Holm p | Welch p | verdict |" + header,
        "|---|---|---|---|---|---|---|---|---|---|" + rule,
    ]
    lines += [_against_partial_row(r, per_task) for r in table.itertuples()]
    lines.append("")
    return lines


def _against_partial_row(r, per_task: bool) -> str:
    """One Markdown row of a test against partial, with its ``policy`` where the table has
    one (:func:`played_frame`)."""
    faced = "" if r.against == BASELINE_METHOD else f"{r.against}: "
    policy = f" {r.policy} |" if hasattr(r, "policy") else ""
    return (
        f"| {r.task} | {r.algorithm} | {r.method} |{policy} {_num(r.mean)} ({r.seeds}) | "
        f"{faced}{_num(r.partial_mean)} ({r.partial_seeds}) | {_test_cells(r, per_task)}"
    )


def _reference_clause(table: pd.DataFrame) -> str:
    """The words for the rows against another algorithm's partial runs, where there are some."""
    faced = sorted(set(table["against"]) - {BASELINE_METHOD}) if "against" in table else []
    if not faced:
        return ""
    return (
        f" (and, named in the partial column, every other algorithm's partial and method runs "
        f"against {', '.join(faced)}: `grl report --reference`)"
    )


def _between_methods_section(table: pd.DataFrame) -> list[str]:
    if table.empty:
        return []
    per_task, sentence, header, rule = _families(table)
    lines = [
        "### Methods against each other, task by task",
        "",
        (
            "Every two methods of one algorithm (partial aside: see above) on one task, with "
            "the tests of the table above, Holm-adjusted over the "
            f"{len(table)} comparison(s) of this table, a family of its own. `above`: the "
            "first method scores higher. With k comparisons and 5 seeds a side the smallest "
            "adjusted p is k x 0.008, so from 7 comparisons on no verdict can be significant "
            "at 5 seeds: read P(X > Y) and the unadjusted p as description then." + sentence
        ),
        "",
        "| Task | Algorithm | method | other | mean (seeds) | other (seeds) | P(X > Y) | "
        "Mann-Whitney p | Holm p | Welch p | verdict |" + header,
        "|---|---|---|---|---|---|---|---|---|---|---|" + rule,
    ]
    for r in table.itertuples():
        lines.append(
            f"| {r.task} | {r.algorithm} | {r.method} | {r.other} | {_num(r.mean)} ({r.seeds}) | "
            f"{_num(r.other_mean)} ({r.other_seeds}) | {_test_cells(r, per_task)}"
        )
    lines.append("")
    return lines


# --------------------------------------------------------------------------- Markdown
def _num(x: float) -> str:
    return f"{x:.2f}"


def _ours_cell(row) -> str:
    if row is None or row["n_runs"] == 0:
        return "—"
    n = int(row["n_seeds"])
    if n == 0:
        text = "no episodes yet"
    elif math.isnan(row["se"]):
        text = f"{_num(row['mean'])} (1 seed)"
    else:
        text = f"{_num(row['mean'])} ± {_num(row['se'])} ({n} seeds)"
    if row["n_unfinished"]:
        text += f" ⚠ {int(row['n_unfinished'])} unfinished"
    return text


def _thesis_cell(row) -> str:
    if row is None or math.isnan(row["thesis_mean"]):
        return "—"
    return f"{_num(row['thesis_mean'])} ± {_num(row['thesis_se'])}"


def _task_section(
    task: str,
    table: pd.DataFrame,
    runs: pd.DataFrame,
    figures: dict[str, list[Path]],
    out: Path,
    escapes: pd.DataFrame,
) -> list[str]:
    rows = table[table["task"] == task]
    task_runs = runs[runs["task"] == task]
    observabilities = _observability_order(rows["observability"])
    metric = rows["metric"].iloc[0]
    lines = [f"## {task}", ""]
    ids = ", ".join(f"`{t}`" for t in sorted(task_runs["task_id"].unique()))
    lines.append(
        f"Metric: `{metric}`; {len(task_runs)} runs ({int(task_runs['finished'].sum())} "
        f"finished), task id(s) {ids}."
    )
    lines.append("")
    header = ["Algorithm"]
    for o in observabilities:
        header += [f"{o} (ours)", f"{o} (thesis)"]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for algorithm in sorted(rows["algorithm"].unique()):
        cells = [algorithm]
        for o in observabilities:
            match = rows[(rows["algorithm"] == algorithm) & (rows["observability"] == o)]
            row = match.iloc[0] if len(match) else None
            cells += [_ours_cell(row), _thesis_cell(row)]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines += _against_thesis_section(rows)
    lines += _privileged_last40_section(task_runs)
    lines += _references_section(task, rows, task_runs, escapes)
    if task in figures:
        png, pdf = (Path(os.path.relpath(p, out)).as_posix() for p in figures[task])
        lines.append(f"![{task}: learning curve and entropy]({png})")
        lines.append("")
        lines.append(f"Figure: [{png}]({png}), [{pdf}]({pdf}).")
        lines.append("")
    return lines


def _against_thesis_section(rows: pd.DataFrame) -> list[str]:
    """Each cell with seeds of ours and a thesis value: how far apart, and is it significant."""
    both = rows[(rows["n_seeds"] > 0) & rows["thesis_mean"].notna()]
    if both.empty:
        return []
    lines = [
        "Against the thesis: the difference of the means, the same in the thesis's seed "
        "standard deviations (its SE × √seeds), and Welch's t-test of the two means (two-sided; "
        "from each side's mean, SE and seeds); the seeds of ours that would detect the gap at the "
        "5% level with 80% power if they spread as the thesis's (docs/report.md).",
        "",
        "| Algorithm | observability | ours − thesis | in thesis SDs | Welch t (df) | p | verdict "
        "| seeds to resolve |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for _, row in both.iterrows():
        test = (
            "—" if math.isnan(row["welch_t"]) else f"{row['welch_t']:.2f} ({row['welch_df']:.0f})"
        )
        p, z = dash(row["welch_p"], ".3g"), dash(row["thesis_z"], "+.2f")
        said = verdict(row, row["se"], int(row["n_seeds"]))
        lines.append(
            f"| {row['algorithm']} | {row['observability']} | "
            f"{row['mean'] - row['thesis_mean']:+.2f} | {z} | {test} | {p} | {said} "
            f"| {seeds_text(row['seeds_to_resolve'])} |"
        )
    lines.append("")
    return lines


def _privileged_last40_section(runs: pd.DataFrame) -> list[str]:
    """A warning per cell tested on the partial view whose last 40 training episodes used the
    full state (a guidance schedule that ends at or after the run's end, a DAgger teacher
    still acting): such a cell is not the partial-view policy's own score."""
    lines = []
    tested_partial = runs[runs["observability"] != "full"]
    for (algorithm, observability), cell in tested_partial.groupby(["algorithm", "observability"]):
        shares = cell["last40_full_share"].dropna()
        if len(shares) and shares.max() > 0:
            lines.append(
                f"⚠ {algorithm} {observability}: the last {LAST_N} training episodes of "
                f"{int((shares > 0).sum())} of {len(cell)} seeds used the full state (full-view "
                f"samples or a teacher's actions; {shares.mean():.1%} of their steps on "
                f"average), so the cell is not the partial-view policy's own score; its "
                f"evaluation episodes (`eval.csv`) are."
            )
    return [*lines, ""] if lines else []


def _registry_field(task: str, name: str):
    """The registry's ``name`` field of a task by its report name (the first entry of that
    name that sets it), ``None`` if none does."""
    for spec in TASKS.values():
        if spec.report_name == task and getattr(spec, name) is not None:
            return getattr(spec, name)
    return None


def _references_of(task: str):
    """The registry's reference function of a task by its report name, ``None`` if none."""
    return _registry_field(task, "references")


def _cell_last40(runs: pd.DataFrame, algorithm: str, observability: str) -> np.ndarray:
    """The last-40 scores of one cell's runs."""
    cell = runs[(runs["algorithm"] == algorithm) & (runs["observability"] == observability)]
    return cell["last40"].dropna().to_numpy(float)


def task_references(task: str, env_kwargs: dict | None = None) -> dict[str, float]:
    """Reference values of a task, by its report name (``RockSample(4,4)``), from the task
    registry, for runs made with ``env_kwargs``; empty for a task without any."""
    references = _references_of(task)
    return {} if references is None else references(dict(env_kwargs or {}))


# A seed whose last-40 mean lies this close to a reference value ended at it: the exit policy
# of RockSample scores 8.57375 in every episode, so a run that took it matches to the digit.
AT_REFERENCE = 1e-3


def _references_section(
    task: str, rows: pd.DataFrame, runs: pd.DataFrame, escapes: pd.DataFrame
) -> list[str]:
    """Our cells against the task's reference values: each cell's mean minus each value, and
    how many of the cell's seeds ended at a value (a run that settled on that policy)."""
    ours = rows[rows["n_seeds"] > 0]
    if _references_of(task) is None or ours.empty:
        return []
    references = _runs_references(task, runs)
    if references is None:
        options = sorted(set(runs["env_kwargs"]))
        return [
            f"Reference values: not given, the runs of {task} differ in their task options "
            f"({'; '.join(options)}).",
            "",
        ]
    listed = "; ".join(f"{label} {_num(value)}" for label, value in references.items())
    lines = [
        f"Reference values: {listed}. Our cells' distance to each (mean minus value), and the "
        f"seeds whose last-{LAST_N} mean ended at one (within {AT_REFERENCE:g}):",
        "",
    ]
    lines.append("| Cell | ours | " + " | ".join(references) + " | seeds at a value |")
    lines.append("|" + "---|" * (3 + len(references)))
    for row in ours.itertuples():
        gaps = " | ".join(f"{row.mean - value:+.2f}" for value in references.values())
        last40 = _cell_last40(runs, row.algorithm, row.observability)
        counts = {
            label: int(np.sum(np.abs(last40 - value) <= AT_REFERENCE))
            for label, value in references.items()
        }
        at = [f"{n} of {len(last40)} {label}" for label, n in counts.items() if n]
        lines.append(
            f"| {row.algorithm} {row.observability} | {_num(row.mean)} | {gaps} | "
            f"{'; '.join(at) or 'none'} |"
        )
    lines.append("")
    trap = _trap_of(task)
    if trap in references:
        lines += _escape_section(trap, references[trap], escapes[escapes["task"] == task])
    return lines


def _runs_references(task: str, runs: pd.DataFrame) -> dict[str, float] | None:
    """The task's reference values for its runs' task options; ``None`` where the runs of the
    task differ in them (another layout has other values)."""
    options = sorted(set(runs["env_kwargs"]))
    return task_references(task, json.loads(options[0])) if len(options) == 1 else None


def _trap_of(task: str) -> str | None:
    """The label of the task's trap (:attr:`guided_rl.envs.registry.Task.trap`), by report name."""
    return _registry_field(task, "trap")


ESCAPE_COLUMNS = [
    "task", "algorithm", "observability", "seeds", "escaped", "thesis_share",
    "thesis_escape_value", "expected", "side", "p",
]  # fmt: skip


def escapes_frame(table: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """``escapes.csv``: per cell of a task with a trap (:attr:`~guided_rl.envs.registry.Task.trap`)
    and a thesis cell, how many seeds ended above the trap (by more than :data:`AT_REFERENCE`),
    the thesis's cell read as a two-point mixture of the trap and escaping runs
    (:func:`~guided_rl.analysis.stats.two_point_reading`: ``thesis_share`` escaping, at
    ``thesis_escape_value``), the count that share predicts and how likely ours is under it
    (:func:`~guided_rl.analysis.stats.escape_count_p`: ``side`` "as few" or "as many", ``p``).
    Tasks whose runs differ in their task options are left out (their trap differs)."""
    out = []
    for task in sorted(runs["task"].unique()):
        trap, task_runs = _trap_of(task), runs[runs["task"] == task]
        references = _runs_references(task, task_runs) if trap else None
        if not references or trap not in references:
            continue
        cells = table[(table["task"] == task) & (table["n_seeds"] > 0)]
        cells = cells[cells["thesis_mean"].notna()]
        out += [dict(task=task, **r) for r in _escape_rows(references[trap], cells, task_runs)]
    return pd.DataFrame(out, columns=ESCAPE_COLUMNS)


def _escape_rows(trap_value: float, cells: pd.DataFrame, runs: pd.DataFrame) -> list[dict]:
    out = []
    for row in cells.itertuples():
        last40 = _cell_last40(runs, row.algorithm, row.observability)
        escaped = int(np.sum(last40 > trap_value + AT_REFERENCE))
        share, value = two_point_reading(
            row.thesis_mean, row.thesis_se, int(row.thesis_seeds), trap_value
        )
        side, p = escape_count_p(escaped, len(last40), share)
        out.append(
            dict(
                algorithm=row.algorithm, observability=row.observability, seeds=len(last40),
                escaped=escaped, thesis_share=share, thesis_escape_value=value,
                expected=len(last40) * share, side=side, p=p,
            )
        )  # fmt: skip
    return out


def _escape_section(label: str, trap_value: float, escapes: pd.DataFrame) -> list[str]:
    rows = [r for r in escapes.to_dict("records") if np.isfinite(r["thesis_share"])]
    if not rows:
        return []
    lines = [
        f"Escaping the trap ({label}, {_num(trap_value)}): the seeds whose last-{LAST_N} mean "
        f"ended above it, against the thesis's cell read as a mixture of runs at the trap and "
        "escaping runs all at one value, the reading its mean and seed spread give "
        "(docs/report.md): the share of its runs that escaped and their value, the seeds of "
        "ours that share predicts, and the exact binomial probability of a count as far from "
        "it as ours (one-sided).",
        "",
        "| Cell | escaped (ours) | thesis: share escaping | thesis: their value "
        "| expected of ours | P(count) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        p = "—" if not np.isfinite(r["p"]) else f"{r['p']:.3g} ({r['side']})"
        value = dash(r["thesis_escape_value"], ".2f")
        lines.append(
            f"| {r['algorithm']} {r['observability']} | {r['escaped']} of {r['seeds']} | "
            f"{r['thesis_share']:.2f} | {value} | {r['expected']:.1f} | {p} |"
        )
    lines.append("")
    return lines


def _aggregate_section(
    aggregate: pd.DataFrame,
    runs: pd.DataFrame,
    against: pd.DataFrame,
    between: pd.DataFrame,
    reference: str | None = None,
    normalise: str = "runs",
) -> list[str]:
    lines = [
        "## Aggregate across tasks",
        "",
        (
            f"Scores are each run's last-{LAST_N} mean, normalised {NORMALISATIONS[normalise].text} "
            f"(`--normalise {normalise}`). "
            "The IQM (interquartile mean, the mean of the middle 50% of runs pooled over "
            "tasks) and its 95% CI come from a stratified bootstrap that resamples the seeds "
            "within each task (Agarwal et al. 2021). Groups that ran on different tasks are "
            "not directly comparable; see the task list."
        ),
        "",
    ]
    iqm_rows = aggregate[aggregate["statistic"] == "iqm"]
    if iqm_rows.empty:
        lines += ["No run has episodes yet.", ""]
    else:
        lines += [
            "| Algorithm | Regime | IQM | 95% CI | Tasks | Runs |",
            "|---|---|---|---|---|---|",
        ]
        for r in iqm_rows.itertuples():
            lines.append(
                f"| {r.algorithm} | {r.regime} | {r.estimate:.3f} | "
                f"[{r.ci_low:.3f}, {r.ci_high:.3f}] | {r.tasks.replace(';', ', ')} | "
                f"{r.n_runs} |"
            )
        lines.append("")
    lines += [
        "### Probability of improvement over partial",
        "",
        (
            "P(X > Y) of a run X of a method (guided, asymmetric, ...) over a partial run Y of "
            "the same algorithm and task" + _reference_clause(against) + " "
            "(Mann-Whitney: each pair counts 1 if X > Y, 1/2 if tied), averaged over the tasks "
            "where both exist; 95% CI from a stratified bootstrap. 0.5 means no difference."
        ),
        "",
    ]
    poi = aggregate[aggregate["statistic"] == "probability_of_improvement"]
    if poi.empty:
        lines += ["No algorithm has both guided and partial runs on a common task.", ""]
    else:
        lines += [
            "| Algorithm | P(X > Y) | Estimate | 95% CI | Tasks | Runs |",
            "|---|---|---|---|---|---|",
        ]
        for r in poi.itertuples():
            contender, baseline = r.regime.split(">")
            lines.append(
                f"| {r.algorithm} | P({contender} > {baseline}) | {r.estimate:.3f} | [{r.ci_low:.3f}, "
                f"{r.ci_high:.3f}] | {r.tasks.replace(';', ', ')} | {r.n_runs} |"
            )
        lines.append("")
        lines += _comparison_caveats(runs, reference)
    lines += _against_partial_section(against)
    lines += _between_methods_section(between)
    return lines


def _mean_se_text(values: np.ndarray) -> str:
    """``mean ± se`` of ``values`` (the mean alone for one)."""
    mean, se, n = mean_se(values)
    return _num(mean) if n < 2 else f"{_num(mean)} ± {_num(se)}"


def _played_section(runs: pd.DataFrame, played: pd.DataFrame) -> list[str]:
    """The final policies that ``grl eval`` played, cell by cell, beside the same seeds'
    last-40, and their tests against partial (:func:`played_frame`); nothing where no run
    was played."""
    finished = runs[runs["finished"].astype(bool)]
    finished = finished.assign(played=np.isfinite(finished["played_episodes"].to_numpy(float)))
    if not finished["played"].any():
        return []
    lines = [
        "## The final policy, played (`grl eval`)",
        "",
        (
            f"The tables' last-{LAST_N} is the training policy's, its exploration included, "
            "over the episodes of its last updates. Here is the final model (`model.zip`) of "
            "each finished run that `grl eval RUN --episodes N` played on its test view (its "
            "latest rows in `grl_eval.csv`): the mean of the task's metric over N episodes, "
            "deterministic and stochastic, then the mean over those seeds ± the standard "
            f"error, beside the last-{LAST_N} of the same seeds. A second measure beside the "
            "table's: where the two disagree it says what the last-40 hides, not that a test "
            "gets a second chance."
        ),
        "",
        "| Task | Algorithm | Observability | seeds played (finished) | episodes | "
        f"deterministic | stochastic | last-{LAST_N} (same seeds) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    order = ["task", "algorithm", "observability"]
    for (task, algorithm, observability), cell in finished.groupby(order, sort=True):
        cell_played = cell[cell["played"]]
        if cell_played.empty:
            continue
        episodes = sorted({int(e) for e in cell_played["played_episodes"]})
        episodes_text = f"{episodes[0]}" + (f"-{episodes[-1]}" if len(episodes) > 1 else "")
        shown = [
            _mean_se_text(cell_played[c].to_numpy(float))
            for c in ("played_deterministic", "played_stochastic", "last40")
        ]
        lines.append(
            f"| {task} | {algorithm} | {observability} | {len(cell_played)} ({len(cell)}) | "
            f"{episodes_text} | " + " | ".join(shown) + " |"
        )
    lines.append("")
    if played.empty:
        return lines
    lines += [
        (
            "Each method's played seeds against the partial seeds it faces in the tests "
            "above, policy by policy ([played.csv](played.csv)): the columns of those tests, "
            f"Holm-adjusted over these {len(played)} comparison(s)."
        ),
        "",
        "| Task | Algorithm | method | policy | mean (seeds) | partial (seeds) | P(X > Y) | "
        "Mann-Whitney p | Holm p | Welch p | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_against_partial_row(r, False) for r in played.itertuples()]
    lines.append("")
    return lines


def _comparison_caveats(runs: pd.DataFrame, reference: str | None = None) -> list[str]:
    """What a P(method > partial) above does not control for: a method's runs with another
    budget than the partial runs they face (a student given a teacher's steps on top), or
    whose last-40 episodes used the full state (a teacher's actions, full samples still
    drawn)."""
    lines, flagged = [], set()
    finished = runs[runs["finished"].astype(bool)]
    pairs = [
        (task, method[method["task"] == task], partial[partial["task"] == task], against)
        for _algo, _regime, method, partial, against in _contenders(finished, reference)
        for task in sorted(set(method["task"]) & set(partial["task"]))
    ]
    for task, method, partial, against in sorted(pairs, key=lambda p: p[0]):
        name = method["algorithm"].iloc[0]
        theirs, ours = sorted(set(partial["budget"])), sorted(set(method["budget"]))
        if ours != theirs:
            lines.append(
                f"⚠ {task} {name}: budget {', '.join(f'{b:.0f}' for b in ours)} against "
                f"{against}'s {', '.join(f'{b:.0f}' for b in theirs)}: its P(> {against}) "
                "compares unequal budgets."
            )
        shares = method["last40_full_share"].to_numpy(float)
        used = int(np.sum(np.nan_to_num(shares) > 0))
        if used and (task, name) not in flagged:
            flagged.add((task, name))
            lines.append(
                f"⚠ {task} {name}: the last {LAST_N} training episodes of {used} of "
                f"{len(method)} seeds used the full state (full samples or a teacher's "
                "actions): its P(> partial) is not the partial-view policy's alone."
            )
    return [*lines, ""] if lines else []


RUN_COLUMNS = (
    "task",
    "algorithm",
    "observability",
    "seed",
    "finished",
    "steps",
    "budget",
    "episodes",
    "last40",
    "last40_full_share",
    "teacher_steps",
    "eval_step",
    "eval_deterministic",
    "eval_stochastic",
    "played_episodes",
    "played_deterministic",
    "played_stochastic",
    "wall_minutes",
    "resumed_from_step",
    "code",
    "stack",
    "setting",
    "path",
)


def runs_root(runs: pd.DataFrame) -> Path:
    """The deepest folder that holds every run (the run table's paths are relative to it)."""
    here = runs[~runs["earlier"].astype(bool)] if "earlier" in runs else runs
    paths = [os.path.abspath(p) for p in here["path"]] or [os.path.abspath(".")]
    root = os.path.commonpath(paths)
    return Path(os.path.dirname(root) if len(paths) == 1 else root)


def runs_frame(runs: pd.DataFrame, with_run: bool = False) -> pd.DataFrame:
    """One row per run (sorted by task, algorithm, observability, seed), paths relative to
    :func:`runs_root`; with ``with_run`` also the run set's ``run`` index of each row."""
    root = runs_root(runs)
    frame = runs.sort_values(["task", "algorithm", "observability", "seed"]).loc[
        :, list(RUN_COLUMNS) + (["run"] if with_run else [])
    ]
    earlier = runs.loc[frame.index, "earlier"].astype(bool) if "earlier" in runs else False
    frame["path"] = [
        p if e else Path(os.path.relpath(p, root)).as_posix()
        for p, e in zip(frame["path"], np.broadcast_to(earlier, len(frame)), strict=True)
    ]
    return frame.reset_index(drop=True)


def _runs_section(runs: pd.DataFrame, listed: pd.DataFrame) -> list[str]:
    """The run table; ``listed`` is :func:`runs_frame` of ``runs`` (also written as runs.csv)."""
    lines = ["## Runs", ""]
    n_unfinished = int((~runs["finished"]).sum())
    if n_unfinished:
        lines += [
            (
                f"⚠ {n_unfinished} unfinished run(s) (no `summary.json`, marked ⚠ below); they are "
                "in the tables and curves as far as they got."
            ),
            "",
        ]
    else:
        lines += ["Every run finished (has `summary.json`).", ""]
    lines += [
        (
            f"Last-40: the run's mean over its last {LAST_N} training episodes (the table "
            "metric). Evaluation: the last periodic evaluation on the test view (`eval.csv`), "
            "deterministic / stochastic policy. Minutes: wall time, of the last session when the "
            f"run was resumed. Run folders under `{runs_root(runs).as_posix()}`; a run of an "
            "earlier report is named by the report that first listed its folder (runs.csv "
            "keeps every report it came through); also in [runs.csv](runs.csv)."
        ),
        "",
        "| Run | Algorithm | Observability | Seed | Steps | Episodes | Last-40 | Evaluation "
        "(step) | Minutes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in listed.itertuples():
        steps = f"{int(r.steps)}"
        if not r.finished:
            budget = "?" if r.budget is None or pd.isna(r.budget) else f"{int(r.budget)}"
            steps = f"⚠ {steps} of {budget}"
        evaluation = (
            "—"
            if pd.isna(r.eval_step)
            else f"{r.eval_deterministic:.3f} / {r.eval_stochastic:.3f} ({int(r.eval_step)})"
        )
        minutes = "—" if pd.isna(r.wall_minutes) else f"{r.wall_minutes:.1f}"
        if not pd.isna(r.resumed_from_step):
            minutes += f" (from step {int(r.resumed_from_step)})"
        lines.append(
            f"| `{earliest_source(r.path)}` | {r.algorithm} | {r.observability} | {r.seed} | "
            f"{steps} | {r.episodes} | {r.last40:.3f} | {evaluation} | {minutes} |"
        )
    lines.append("")
    dup = runs.groupby(["task", "algorithm", "observability", "seed"]).size()
    dup = dup[dup > 1]
    if len(dup):
        lines += [
            "⚠ Repeated seeds (each run counts as one sample): "
            + "; ".join(f"{t} {a} {o} seed {s} ×{n}" for (t, a, o, s), n in dup.items()),
            "",
        ]
    return lines


def _check_preset_runs(runs: pd.DataFrame, variants: dict[str, str]) -> list[str]:
    """Every finished run summarised as variant ``preset`` must be exactly what a preset makes.

    Returns the paths of the runs it could not check: runs of earlier reports whose
    ``runs.csv`` predates the recorded setting (their folders are elsewhere, so nothing here
    says how they were made). They stay in the summary, and the report names them
    (:func:`_unchecked_note`): refusing them would drop published cells, passing them silently
    would claim a check that did not happen."""
    named = runs["algorithm"].map(lambda a: variant_of(variants, a)) == "preset"
    unchecked = []
    for row in runs[runs["finished"].astype(bool) & named].itertuples():
        path = row.path
        if getattr(row, "earlier", False):
            # A run of an earlier report: checked through its recorded setting
            if not isinstance(row.setting, str) or not row.setting:
                unchecked.append(str(path))
                continue
            config = {**json.loads(row.setting), "algo": row.algo, "regime": row.regime,
                      "seed": int(row.seed)}  # fmt: skip
        else:
            config = json.loads((Path(path) / "config.json").read_text())
        mismatch = preset_mismatch(config)
        if mismatch:
            raise ValueError(
                f"{path} is not a preset run ({mismatch}); name its variant with --variant"
            )
    return unchecked


def _unchecked_note(unchecked: list[str]) -> list[str]:
    """The report's word on the runs it summarised as ``preset`` without checking them."""
    if not unchecked:
        return []
    first = sorted({earliest_source(path).split(EARLIER_SEPARATOR)[0] for path in unchecked})
    n = len(unchecked)
    runs = f"{n} run{'s' * (n > 1)} summarised as variant `preset` {'were' if n > 1 else 'was'}"
    return [
        f"{runs} not checked against the presets: they come from "
        f"{', '.join(f'`{f}`' for f in first)}, older than the recorded setting (the run "
        "table lists them).",
        "",
    ]


def _variant_note(cells: pd.DataFrame | None) -> list[str]:
    """The report's word on the algorithms its summary rows ``cells`` file under a variant
    other than ``preset``: its tables name them as a preset's would, so a reader learns the
    variant here."""
    if cells is None:
        return []
    other = cells[cells["variant"] != "preset"].drop_duplicates(["variant", "algorithm"])
    if other.empty:
        return []
    named = "; ".join(
        f"{', '.join(sorted(group['algorithm']))}: `{name}`"
        for name, group in other.groupby("variant", sort=False)
    )
    return [f"Variants (summary.csv's `variant`; the tables name the algorithm only): {named}.", ""]


def _earlier_note(runs: pd.DataFrame, earlier: list[str | Path]) -> list[str]:
    """The report's word on the runs it knows only from earlier reports' runs.csv."""
    n = int(runs["earlier"].astype(bool).sum()) if "earlier" in runs else 0
    if not n:
        return []
    files = ", ".join(f"`{f}`" for f in earlier)
    earlier_runs = runs[runs["earlier"].astype(bool)]
    drawn = int(earlier_runs["curves"].astype(bool).sum()) if "curves" in runs else 0
    curves = (
        "in the curves none (their reports stored no curves.csv)"
        if not drawn
        else "in the curves all, as their reports' curves.csv stored them"
        if drawn == n
        else f"in the curves the {drawn} whose reports stored them in a curves.csv"
    )
    return [
        f"{n} of these runs come from earlier reports ({files}), whose run folders are on "
        "another machine: they are in the tables and statistics with their last-40 scores and "
        f"last evaluations, {curves} (the run table names the report that first listed each).",
        "",
    ]


def _reference_algo(runs: pd.DataFrame, reference: str) -> str:
    """``reference`` as an algorithm key (``copos`` or its label ``COPOS``), which must have
    finished partial runs here."""
    keys = {algo.lower(): algo for algo in ALGORITHMS} | {
        algorithm_label(algo).lower(): algo for algo in ALGORITHMS
    }
    algo = keys.get(str(reference).lower())
    if algo is None:
        hint = did_you_mean(str(reference).lower(), sorted(keys))
        raise ValueError(
            f"--reference {reference}: not an algorithm{hint} "
            f"(one of {', '.join(sorted(ALGORITHMS))})"
        )
    finished = runs[runs["finished"].astype(bool)]
    if not ((finished["algo"] == algo) & (finished["regime"] == BASELINE_METHOD)).any():
        raise ValueError(f"--reference {reference}: no finished {algorithm_label(algo)} "
                         f"{BASELINE_METHOD} run to compare with")  # fmt: skip
    return algo


def _no_runs() -> RunSet:
    """A run set without runs (a report made from earlier reports' runs.csv alone)."""
    return RunSet(
        runs=pd.DataFrame(
            columns=[
                "run",
                "path",
                "earlier",
                "curves",
                "task",
                "algorithm",
                "observability",
                "seed",
                "setting",
            ]
        ),  # fmt: skip
        episodes=pd.DataFrame(columns=["run", "step", "curve"]),
        progress=pd.DataFrame(columns=["run", "step", "entropy"]),
    )


def build_report(
    paths: list[str | Path],
    out: str | Path,
    n_boot: int = N_BOOT,
    seed: int = 0,
    summary: str | Path | None = None,
    variant: str | list[str] = "preset",
    earlier: list[str | Path] = (),
    reference: str | None = None,
    normalise: str = "runs",
) -> Path:
    """Analyse the run folders under ``paths`` and write a report into the folder ``out``.

    Writes ``report.md`` (per-task tables of ours beside the thesis's numbers, figures,
    aggregate statistics, every run), ``tables.csv`` (one row per task x algorithm x
    observability: ``task, algorithm, observability, metric, mean, se, n_seeds, thesis_mean,
    thesis_se`` then ``thesis_seeds, n_runs, n_unfinished``), ``aggregate.csv`` (IQM and
    probability of improvement with CIs), ``runs.csv`` (one row per run: the columns
    of :data:`RUN_COLUMNS`), ``curves.csv`` (each run's curves on its figure's grid:
    :func:`~guided_rl.analysis.plots.curves_frame`), ``against_partial.csv`` where a method faces partial runs
    (:func:`against_partial_frame`), ``between_methods.csv`` where two methods of one
    algorithm share a task (:func:`between_methods_frame`) and ``figures/<task>.png`` /
    ``.pdf``.

    Args:
        paths: run folders or trees of them (searched recursively); may be empty when
            ``earlier`` is given.
        out: output folder (created).
        n_boot: bootstrap resamples for bands and CIs.
        seed: seed of every bootstrap; the same inputs and seed give identical files.
        summary: a ``summary.csv`` to merge this report's finished cells into (see
            :mod:`guided_rl.analysis.summary`), as variant ``variant`` (``NAME`` or a list of
            ``NAME`` / ``ALGORITHM=NAME``); runs named ``preset`` must be exactly a preset's.
        earlier: ``runs.csv`` files of earlier reports whose run folders are not here: their
            finished runs join the tables and statistics, and the curves where their report
            stored a ``curves.csv`` (:func:`~guided_rl.analysis.runs.add_earlier_runs`).
        reference: an algorithm (``copos``) whose partial runs every other algorithm's
            partial runs and methods face too, in the probability of improvement and the
            tests against partial (:func:`against_partial_frame`).
        normalise: how the aggregate puts tasks on one scale, a key of
            :data:`NORMALISATIONS`: ``runs`` (min-max over the report's runs of each task; it
            moves with the runs a report holds) or ``thesis`` (against the range of the
            thesis's cells of each task: the same scale in every report).

    Returns:
        The path of ``report.md``.

    Raises:
        ValueError: a path does not exist, no run folder is found, or a run's file cannot be
            read (the message names the file).
    """
    runset = load_runs(list(paths), skip_broken=True) if paths or not earlier else _no_runs()
    runset = add_earlier_runs(runset, list(earlier))
    if runset.runs.empty:
        raise ValueError("no finished run in " + ", ".join(map(str, earlier)))
    unchecked: list[str] = []
    cells = merged = None
    if summary is not None:
        variants = parse_variants(variant)
        unchecked = _check_preset_runs(runset.runs, variants)
        # an unnamed cell or a file that is not a summary is refused before anything is written
        cells = summary_rows(runset.runs, variants)
        merged = merged_summary(summary, cells)
    if reference is not None:
        reference = _reference_algo(runset.runs, reference)
    if normalise not in NORMALISATIONS:
        raise ValueError(f"--normalise {normalise}: expected one of {', '.join(NORMALISATIONS)}")
    # before the output folder: a task the thesis lacks (--normalise thesis) is refused here
    aggregate = aggregate_frame(
        runset, n_boot=n_boot, seed=seed, reference=reference, normalise=normalise
    )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = table_frame(runset)
    figures = plot_tasks(runset, out / "figures", n_boot=n_boot, seed=seed)
    table.to_csv(out / "tables.csv", index=False)
    listed = runs_frame(runset.runs, with_run=True)
    paths = dict(zip(listed.pop("run").astype(int), listed["path"], strict=True))
    listed.to_csv(out / "runs.csv", index=False)
    # the curves travel with runs.csv, so a report made elsewhere from it still draws them
    curves_frame(runset, paths).to_csv(out / CURVES_FILE, index=False, float_format="%.7g")
    aggregate.to_csv(out / "aggregate.csv", index=False)
    against = against_partial_frame(runset, reference=reference)
    if len(against):
        against.to_csv(out / "against_partial.csv", index=False)
    between = between_methods_frame(runset)
    if len(between):
        between.to_csv(out / "between_methods.csv", index=False)
    escapes = escapes_frame(table, runset.runs)
    if len(escapes):
        escapes.to_csv(out / "escapes.csv", index=False)
    played = played_frame(runset, reference=reference)
    if len(played):
        played.to_csv(out / "played.csv", index=False)

    runs = runset.runs
    n_unfinished = int((~runs["finished"]).sum())
    lines = [
        "# guided_rl report",
        "",
        (
            f"{len(runs)} runs ({len(runs) - n_unfinished} finished, {n_unfinished} unfinished) "
            f"on {runs['task'].nunique()} task(s). Bootstrap: {n_boot} resamples, seed {seed}."
        ),
        "",
        *_earlier_note(runs, earlier),
        *_unchecked_note(unchecked),
        *_variant_note(cells),
        (
            f"Table cells: for each seed the mean return of its last {LAST_N} training episodes "
            "(discounted, gamma 0.95, for RockSample), then the mean over seeds ± the standard "
            "error std(ddof=1)/sqrt(seeds), as in the thesis's tables 4.4-4.6. Guided runs are "
            "`<ALGO>-guided` under the partial (noisy) observability. Figures: learning curve (top) "
            "and entropy (bottom), full observations left and partial right; shaded: bootstrapped "
            "95% CI of the mean over seeds."
        ),
        "",
        "Files: [tables.csv](tables.csv), [aggregate.csv](aggregate.csv), [runs.csv](runs.csv) "
        f"(its runs' curves: [{CURVES_FILE}]({CURVES_FILE}))"
        + (", [against_partial.csv](against_partial.csv)" if len(against) else "")
        + (", [between_methods.csv](between_methods.csv)" if len(between) else "")
        + (", [escapes.csv](escapes.csv)" if len(escapes) else "")
        + (", [played.csv](played.csv)" if len(played) else "")
        + ".",
        "",
    ]
    for task in sorted(runs["task"].unique()):
        lines += _task_section(task, table, runs, figures, out, escapes)
    lines += _aggregate_section(aggregate, runs, against, between, reference, normalise)
    lines += _played_section(runs, played)
    lines += _runs_section(runs, listed)
    if runset.excluded:
        lines += ["", "## Excluded runs", "", "Left out of every table, figure and statistic:", ""]
        lines += [f"- `{path}`: {reason}" for path, reason in runset.excluded]
    report = out / "report.md"
    report.write_text("\n".join(lines).rstrip() + "\n")
    if summary is not None:
        write_summary(summary, merged)
    return report
