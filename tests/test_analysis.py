"""The analysis behind ``grl report``, on synthetic run folders with known numbers."""

from __future__ import annotations

import itertools
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from guided_rl.analysis import build_report, find_runs, load_runs
from guided_rl.analysis import stats as stats_module
from guided_rl.analysis.runs import (
    last_n_series,
    load_thesis_results,
    thesis_labels,
    thesis_task,
)
from guided_rl.analysis.stats import (
    bootstrap_ci,
    bootstrap_curve,
    escape_count_p,
    holm,
    iqm,
    last_n_mean,
    mann_whitney_p,
    mean_se,
    probability_of_improvement,
    seeds_to_resolve,
    stratified_bootstrap_ci,
    stratified_iqm,
    stratified_probability_of_improvement,
    two_point_reading,
    welch_test,
)

ROCK = "guided_rl/RockSample-4-4-v0"
HOPPER = "guided_rl/Hopper-POMDP-v0"


def make_run(
    root: Path,
    name: str,
    task: str,
    algo: str,
    regime: str,
    seed: int,
    returns,
    discounted=None,
    finished: bool = True,
    episode_len: int = 100,
    budget: int | None = None,
) -> Path:
    """Write a run folder whose episode ``i`` ends at step ``(i + 1) * episode_len``."""
    folder = root / name
    folder.mkdir(parents=True)
    returns = np.asarray(returns, dtype=float)
    discounted = returns if discounted is None else np.asarray(discounted, dtype=float)
    steps = (np.arange(len(returns)) + 1) * episode_len
    budget = budget if budget is not None else int(steps[-1]) if len(steps) else 1000
    config = {
        "task": task,
        "algo": algo,
        "regime": regime,
        "seed": seed,
        "steps": budget,
        "n_envs": 1,
        "_meta": {"command": ["grl", "train"]},
    }
    (folder / "config.json").write_text(json.dumps(config))
    pd.DataFrame(
        {
            "step": steps,
            "return": returns,
            "discounted_return": discounted,
            "length": episode_len,
            "full_share": 0.5,
            "p_full": 0.5,
        }
    ).to_csv(folder / "episodes.csv", index=False)
    # Two episodes per iteration; entropy decays with the seed as offset.
    it_steps = steps[1::2]
    pd.DataFrame(
        {
            "step": it_steps,
            "iteration": np.arange(len(it_steps)),
            "p_full": 0.5,
            "full_share": 0.5,
            "entropy": 2.0 * np.exp(-it_steps / 2000.0) + 0.01 * seed,
            "last40_return": 0.0,
            "last40_discounted_return": 0.0,
        }
    ).to_csv(folder / "progress.csv", index=False)
    if finished:
        (folder / "summary.json").write_text(
            json.dumps(
                {
                    "task": task,
                    "algo": algo,
                    "regime": regime,
                    "seed": seed,
                    "steps": int(steps[-1]),
                    "last40_return": float(returns[-40:].mean()),
                    "last40_discounted_return": float(discounted[-40:].mean()),
                }
            )
        )
    return folder


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """A sweep tree: RockSample(4,4) x {COPOS partial, guided, full} and Hopper SAC runs."""
    root = tmp_path_factory.mktemp("runs")
    episodes = np.arange(50, dtype=float)
    for seed in range(3):
        # Discounted returns 0..49 + seed: last-40 mean 29.5 + seed. The undiscounted column
        # is different so that a wrong metric shows.
        make_run(
            root / "rock" / "guided",
            f"s{seed}",
            ROCK,
            "copos",
            "guided",
            seed,
            returns=100 + episodes,
            discounted=episodes + seed,
        )
        make_run(
            root / "rock" / "partial",
            f"s{seed}",
            ROCK,
            "copos",
            "partial",
            seed,
            returns=100 + episodes,
            discounted=episodes / 2 + seed,
        )
        make_run(
            root / "rock" / "full",
            f"s{seed}",
            ROCK,
            "copos",
            "full",
            seed,
            returns=100 + episodes,
            discounted=episodes + 2 * seed,
        )
    for seed in range(2):
        make_run(
            root / "hopper",
            f"partial{seed}",
            HOPPER,
            "sac",
            "partial",
            seed,
            returns=10 * episodes + seed,
        )
        make_run(
            root / "hopper",
            f"guided{seed}",
            HOPPER,
            "sac",
            "guided",
            seed,
            returns=20 * episodes + seed,
        )
    # One unfinished guided SAC run, 20 episodes in.
    make_run(
        root / "hopper",
        "guided9",
        HOPPER,
        "sac",
        "guided",
        9,
        returns=20 * np.arange(20.0),
        finished=False,
        budget=5000,  # the budget of its cell; it stopped at 2000 steps
    )
    return root


@pytest.fixture(scope="module")
def report(tree, tmp_path_factory) -> Path:
    return build_report([tree], tmp_path_factory.mktemp("report"), n_boot=200, seed=3)


# --------------------------------------------------------------------------- naming
def test_thesis_naming():
    assert thesis_task(ROCK) == "RockSample(4,4)"
    assert thesis_task("guided_rl/RockSample-5-7-v0") == "RockSample(5,7)"
    assert thesis_task(HOPPER) == "Hopper"
    assert thesis_task("guided_rl/LunarLander-POMDP-v0") == "LunarLander-POMDP"
    assert thesis_task("acme/Thing-v0") == "acme/Thing"
    assert thesis_labels(ROCK, "copos", "guided") == ("RockSample(4,4)", "COPOS-guided", "partial")
    assert thesis_labels(HOPPER, "sac", "full") == ("Hopper", "SAC", "full")
    noisy = "guided_rl/Noisy-LunarLander-v0"
    assert thesis_labels(noisy, "copos", "guided") == ("Noisy-LunarLander", "COPOS-guided", "noisy")
    assert thesis_labels(noisy, "copos", "partial")[2] == "noisy"
    assert thesis_labels(noisy, "copos", "full")[2] == "full"


def test_thesis_results_parse_rocksample_names():
    # The data file writes RockSample(4,4) unquoted; the loader must keep the name whole.
    thesis = load_thesis_results()
    cell = thesis[(thesis.task == "RockSample(4,4)") & (thesis.algorithm == "COPOS-guided")]
    assert (cell["mean"].item(), cell["se"].item(), cell["metric"].item()) == (
        11.83,
        0.30,
        "discounted_return",
    )
    assert len(thesis) == 81 and set(thesis.observability) == {"full", "partial", "noisy"}


# --------------------------------------------------------------------------- loading
def test_find_runs_tree_and_single(tree):
    runs = find_runs([tree])
    assert len(runs) == 3 * 3 + 2 * 2 + 1
    assert find_runs([tree / "rock" / "full" / "s1"]) == [(tree / "rock" / "full" / "s1").resolve()]
    # A path given twice (or nested in another) is loaded once.
    assert len(find_runs([tree, tree / "hopper"])) == len(runs)


def test_per_seed_last40_and_table(tree, report):
    runset = load_runs([tree / "rock" / "guided"])
    got = runset.runs.sort_values("seed")["last40"].to_numpy()
    np.testing.assert_allclose(got, [29.5, 30.5, 31.5])  # discounted column for RockSample
    assert set(runset.runs["metric"]) == {"discounted_return"}
    hopper = load_runs([tree / "hopper"]).runs
    assert set(hopper["metric"]) == {"return"}
    np.testing.assert_allclose(
        hopper[hopper["seed"] == 0].sort_values("algorithm")["last40"], [10 * 29.5, 20 * 29.5]
    )

    table = pd.read_csv(report.parent / "tables.csv")
    assert list(table.columns[:9]) == [
        "task",
        "algorithm",
        "observability",
        "metric",
        "mean",
        "se",
        "n_seeds",
        "thesis_mean",
        "thesis_se",
    ]
    cell = table[
        (table.task == "RockSample(4,4)")
        & (table.algorithm == "COPOS-guided")
        & (table.observability == "partial")
    ].iloc[0]
    assert cell["mean"] == pytest.approx(30.5)
    assert cell["se"] == pytest.approx(np.std([29.5, 30.5, 31.5], ddof=1) / np.sqrt(3))
    assert cell["n_seeds"] == 3
    assert (cell["thesis_mean"], cell["thesis_se"]) == (11.83, 0.30)
    # The thesis's cells without runs of ours are listed too (TRPO on RockSample).
    assert "TRPO" in set(table[table.task == "RockSample(4,4)"].algorithm)
    # Against the thesis's cell (50 seeds): Welch's test and the gap in thesis seed SDs.
    expected = sps.ttest_ind_from_stats(
        30.5, np.std([29.5, 30.5, 31.5], ddof=1), 3, 11.83, 0.30 * np.sqrt(50), 50, equal_var=False
    )
    assert cell["welch_t"] == pytest.approx(expected.statistic)
    assert cell["welch_p"] == pytest.approx(expected.pvalue)
    assert cell["thesis_z"] == pytest.approx((30.5 - 11.83) / (0.30 * np.sqrt(50)))
    assert cell["seeds_to_resolve"] == seeds_to_resolve(30.5 - 11.83, 0.30 * np.sqrt(50), 0.30)
    text = report.read_text()
    assert "| COPOS-guided | partial | +18.67 |" in text and "| above |" in text


def test_welch_test_matches_scipy_and_refuses_single_seeds():
    # From mean, SE and n only, as a reader of the thesis's tables has them.
    got = welch_test(775.5, 98.6, 2, 1161.65, 75.75, 50)
    want = sps.ttest_ind_from_stats(
        775.5, 98.6 * np.sqrt(2), 2, 1161.65, 75.75 * np.sqrt(50), 50, equal_var=False
    )
    assert got[0] == pytest.approx(want.statistic) and got[2] == pytest.approx(want.pvalue)
    assert 1 < got[1] < 3  # Welch-Satterthwaite: dominated by our two seeds
    assert all(np.isnan(welch_test(677.0, float("nan"), 1, 1161.65, 75.75, 50)))
    assert all(np.isnan(welch_test(1.0, 0.0, 3, 1.0, 0.0, 50)))


def test_last_n_helpers():
    values = np.arange(100.0)
    assert last_n_mean(values) == pytest.approx(np.mean(values[-40:]))
    assert np.isnan(last_n_mean([]))
    curve = last_n_series(values)
    assert curve[0] == 0 and curve[9] == pytest.approx(4.5)
    assert curve[-1] == pytest.approx(np.mean(values[-40:]))
    mean, se, n = mean_se([1.0, 2.0, 3.0, np.nan])
    assert (mean, n) == (2.0, 3) and se == pytest.approx(1 / np.sqrt(3))
    # ten exit-policy seeds: exactly their value and no spread (np.std says 5.9e-16), so
    # the verdict against the thesis can say that our seeds are all equal
    exit_value = 10 * 0.95**3
    assert np.std([exit_value] * 10, ddof=1) > 0
    assert mean_se([exit_value] * 10) == (exit_value, 0.0, 10)
    assert np.isnan(mean_se([exit_value])[1])


# --------------------------------------------------------------------------- statistics
def test_bootstrap_ci_matches_direct_computation():
    x = np.array([3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0])
    low, high = bootstrap_ci(x, n_boot=500, seed=7)
    rng = np.random.default_rng(7)
    means = x[rng.integers(0, x.size, size=(500, x.size))].mean(axis=1)
    assert (low, high) == tuple(np.percentile(means, [2.5, 97.5]))
    assert low < x.mean() < high
    assert bootstrap_ci(x, n_boot=500, seed=7) == (low, high)  # seeded
    same = bootstrap_ci(np.full(6, 2.5), n_boot=500, seed=1)
    assert same[0] == pytest.approx(2.5) and same[1] == pytest.approx(2.5)


def test_bootstrap_curve_agrees_with_ci_and_skips_missing():
    rng = np.random.default_rng(0)
    curves = rng.normal(size=(5, 4))
    mean, low, high = bootstrap_curve(curves, n_boot=300, seed=2)
    for j in range(4):
        assert (low[j], high[j]) == pytest.approx(bootstrap_ci(curves[:, j], 300, seed=2))
    np.testing.assert_allclose(mean, curves.mean(axis=0))
    curves[0, 3] = np.nan  # seed 0 stopped early: the last point averages the other seeds
    mean, low, high = bootstrap_curve(curves, n_boot=300, seed=2)
    assert mean[3] == pytest.approx(curves[1:, 3].mean())
    assert low[3] <= mean[3] <= high[3]


def test_iqm():
    assert iqm(np.arange(1, 9)) == pytest.approx(np.mean([3, 4, 5, 6]))
    x = np.random.default_rng(1).normal(size=37)
    assert iqm(x) == pytest.approx(sps.trim_mean(x, 0.25))
    scores = {"a": np.arange(1.0, 9.0), "b": np.arange(10.0, 15.0)}
    point, low, high = stratified_iqm(scores, n_boot=300, seed=4)
    assert point == pytest.approx(iqm(np.concatenate(list(scores.values()))))
    assert low <= point <= high
    assert (point, low, high) == pytest.approx(stratified_bootstrap_ci(scores, iqm, 300, 4))


def test_probability_of_improvement():
    better, worse = np.array([5.0, 6.0, 7.0]), np.array([1.0, 2.0, 3.0, 4.0])
    assert probability_of_improvement(better, worse) == 1.0
    assert probability_of_improvement(worse, better) == 0.0
    assert probability_of_improvement(better, better) == 0.5
    assert probability_of_improvement([1.0, 2.0], [2.0]) == 0.25  # a tie counts 1/2
    x = {"t1": better, "t2": better + 10}
    y = {"t1": worse, "t2": worse + 10, "t3": worse}  # t3 has no guided runs: left out
    est, low, high, tasks = stratified_probability_of_improvement(x, y, n_boot=200, seed=0)
    assert (est, low, high, tasks) == (1.0, 1.0, 1.0, ["t1", "t2"])
    est, low, high, _ = stratified_probability_of_improvement(y, x, n_boot=200, seed=0)
    assert (est, low, high) == (0.0, 0.0, 0.0)
    est, low, high, _ = stratified_probability_of_improvement(x, x, n_boot=200, seed=0)
    assert est == 0.5 and low <= 0.5 <= high


# --------------------------------------------------------------------------- the report
def test_mann_whitney_and_holm():
    low, high = [1.0, 2.0, 3.0, 4.0, 5.0], [6.0, 7.0, 8.0, 9.0, 10.0]
    assert mann_whitney_p(high, low) == pytest.approx(2 / 252)  # every pair one way: exact
    x, y = [1.0, 4.0, 6.0, 9.0], [2.0, 3.0, 5.0]
    want = sps.mannwhitneyu(x, y, alternative="two-sided", method="exact").pvalue
    assert mann_whitney_p(x, y) == pytest.approx(want)
    # Exit-policy seeds tie: the p is that of the permutations given the ties, not the normal
    # approximation. 4 escaping seeds of 10 against 10 at the exit value: U is at its largest
    # only when all four escapes fall on one side, P = 2 · C(10, 4) / C(20, 4) = 0.0867
    # (the normal approximation says 0.035).
    exit_value = 10 * 0.95**3
    guided, partial = [exit_value] * 6 + [13.7, 14.9, 11.2, 10.3], [exit_value] * 10
    assert mann_whitney_p(guided, partial) == pytest.approx(2 * math.comb(10, 4) / math.comb(20, 4))
    normal = sps.mannwhitneyu(guided, partial, method="asymptotic").pvalue
    assert normal < 0.05 < mann_whitney_p(guided, partial)
    # 1 escape of 3 against 3: a third of the splits put it on the first side, and one side
    # or the other is as extreme: 2 · C(5, 2) / C(6, 3) = 1
    assert mann_whitney_p([8.57, 8.57, 13.0], [8.57, 8.57, 8.57]) == pytest.approx(1.0)
    # too many splits to enumerate (20 against 20): random splits from a fixed seed, close to
    # the exact 2 · C(20, 8) / C(40, 8)
    many = [exit_value] * 12 + [13.0] * 8, [exit_value] * 20
    assert math.comb(40, 20) > stats_module.EXACT_SPLITS
    exact = 2 * math.comb(20, 8) / math.comb(40, 8)
    assert mann_whitney_p(*many) == pytest.approx(exact, abs=3e-3)
    assert mann_whitney_p(*many) == mann_whitney_p(*many)  # the same seed, the same p
    # the same convention as SciPy's permutation test (2 · the smaller tail, capped at 1), on
    # small tied samples; and one seed on a side, which SciPy's refuses: 2 · 1/4
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, y = (rng.integers(0, 4, size=rng.integers(2, 8)).astype(float) for _ in range(2))
        scipy = sps.mannwhitneyu(x, y, method=sps.PermutationMethod(n_resamples=10**6)).pvalue
        assert mann_whitney_p(x, y) == pytest.approx(scipy)
    assert mann_whitney_p([13.0], [exit_value] * 3) == pytest.approx(0.5)
    assert mann_whitney_p([8.57] * 3, [8.57] * 4) == 1.0  # nothing tells them apart
    assert np.isnan(mann_whitney_p([], [1.0]))
    # Holm: sorted 0.01, 0.03, 0.04 -> 3 * 0.01, max(0.03, 2 * 0.03), max(0.06, 0.04)
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, np.nan]), [0.03, 0.06, 0.06, np.nan])
    assert holm([0.5, 0.9])[1] == 1.0  # capped


def test_each_method_is_tested_against_partial_task_by_task(tmp_path):
    """5 asymmetric seeds all above 5 partial seeds: Mann-Whitney p = 2/252, Holm-adjusted over
    the table's two comparisons, significant; 3 guided seeds cannot be (p >= 0.1)."""
    partial = [1.0, 2.0, 3.0, 4.0, 5.0]
    for seed, value in enumerate(partial):
        make_run(tmp_path, f"p{seed}", ROCK, "trpo", "partial", seed, [value] * 40)
    for seed, value in enumerate([6.0, 7.0, 8.0, 9.0, 10.0]):
        make_run(tmp_path, f"a{seed}", ROCK, "trpo", "asymmetric", seed, [value] * 40)
    for seed, value in enumerate([2.5, 6.0, 7.0]):
        make_run(tmp_path, f"g{seed}", ROCK, "trpo", "guided", seed, [value] * 40)
    make_run(tmp_path, "g3", ROCK, "trpo", "guided", 3, [99.0] * 40, finished=False)
    path = build_report([tmp_path], tmp_path / "report", n_boot=50)
    table = pd.read_csv(tmp_path / "report" / "against_partial.csv").set_index("method")
    asym, guided = table.loc["asymmetric"], table.loc["guided"]
    assert asym["mann_whitney_p"] == pytest.approx(2 / 252)
    assert asym["holm_p"] == pytest.approx(2 * 2 / 252) and asym["verdict"] == "above"
    assert asym["p_improvement"] == 1.0 and asym["difference"] == pytest.approx(5.0)
    assert guided["seeds"] == 3  # the unfinished seed is not tested
    want = sps.mannwhitneyu([2.5, 6.0, 7.0], partial, alternative="two-sided", method="exact")
    assert guided["mann_whitney_p"] == pytest.approx(want.pvalue) and guided["verdict"] == "n.s."
    welch = sps.ttest_ind([6.0, 7.0, 8.0, 9.0, 10.0], partial, equal_var=False).pvalue
    assert asym["welch_p"] == pytest.approx(welch)
    text = path.read_text()
    assert "| RockSample(4,4) | TRPO | asymmetric | 8.00 (5) | 3.00 (5) | 1.00 | 0.00794 |" in text


def test_a_report_of_two_tasks_also_adjusts_each_test_within_its_task(tmp_path):
    """Two tasks, two methods each: Holm over the table's four comparisons and within each
    task's two give different p values (and would give different verdicts past six
    comparisons); a one-task report keeps a single family and no extra columns."""
    cells = {"partial": 1.0, "asymmetric": 6.0, "guided": 3.5}  # seed s scores value + s
    for task, prefix in ((ROCK, "Rock"), (HOPPER, "Hopper")):
        for (regime, value), seed in itertools.product(cells.items(), range(5)):
            scores = [value + seed] * 40
            make_run(tmp_path, f"{prefix}{regime}{seed}", task, "copos", regime, seed, scores)
    path = build_report([tmp_path], tmp_path / "report", n_boot=50)
    table = pd.read_csv(tmp_path / "report" / "against_partial.csv").set_index(["task", "method"])
    above = table.loc[("Hopper", "asymmetric")]
    assert above["holm_p"] == pytest.approx(4 * 2 / 252) and above["verdict"] == "above"
    guided = table.loc[("Hopper", "guided")]
    # the larger p of its task's two keeps its value there, and is doubled over four
    assert guided["task_holm_p"] == pytest.approx(guided["mann_whitney_p"])
    assert guided["holm_p"] == pytest.approx(2 * guided["mann_whitney_p"])
    assert above["task_holm_p"] == pytest.approx(2 * 2 / 252) and above["task_verdict"] == "above"
    text = path.read_text()
    assert "(Hopper 2, RockSample(4,4) 2 comparisons)" in text
    assert "| Holm p (task) | verdict (task) |" in text
    one = build_report([p for p in tmp_path.glob("Rock*")], tmp_path / "one", n_boot=50)
    assert "Holm p (task)" not in one.read_text()
    single = pd.read_csv(tmp_path / "one" / "against_partial.csv")
    assert (single["holm_p"] == single["task_holm_p"]).all()


def test_every_two_methods_are_tested_against_each_other_task_by_task(tmp_path):
    """Three methods of one algorithm on one task: three pairs in registry order, Holm over
    those three alone; partial and another algorithm's lone method make no pair."""
    for seed in range(5):
        make_run(tmp_path, f"g{seed}", ROCK, "copos", "guided", seed, [1.0 + seed] * 40)
        make_run(tmp_path, f"a{seed}", ROCK, "copos", "asymmetric", seed, [6.0 + seed] * 40)
        make_run(tmp_path, f"d{seed}", ROCK, "copos", "distill", seed, [6.5 + seed] * 40)
        make_run(tmp_path, f"p{seed}", ROCK, "copos", "partial", seed, [0.5 + seed] * 40)
        make_run(tmp_path, f"t{seed}", ROCK, "trpo", "asymmetric", seed, [9.0] * 40)
    make_run(tmp_path, "d5", ROCK, "copos", "distill", 5, [-9.0] * 40, finished=False)
    path = build_report([tmp_path], tmp_path / "report", n_boot=50)
    table = pd.read_csv(tmp_path / "report" / "between_methods.csv")
    pairs = list(zip(table["method"], table["other"]))
    assert pairs == [("guided", "asymmetric"), ("guided", "distill"), ("asymmetric", "distill")]
    table = table.set_index(["method", "other"])
    below = table.loc[("guided", "asymmetric")]
    assert below["mann_whitney_p"] == pytest.approx(2 / 252)
    assert below["holm_p"] == pytest.approx(3 * 2 / 252) and below["verdict"] == "below"
    assert below["p_improvement"] == 0.0 and below["difference"] == pytest.approx(-5.0)
    level = table.loc[("asymmetric", "distill")]
    assert level["other_seeds"] == 5  # the unfinished distill seed is not tested
    want = sps.mannwhitneyu(
        [6.0, 7.0, 8.0, 9.0, 10.0],
        [6.5, 7.5, 8.5, 9.5, 10.5],
        alternative="two-sided",
        method="exact",
    )
    assert level["mann_whitney_p"] == pytest.approx(want.pvalue) and level["verdict"] == "n.s."
    assert level["p_improvement"] == pytest.approx(10 / 25)
    text = path.read_text()
    assert "### Methods against each other, task by task" in text
    assert (
        "| RockSample(4,4) | COPOS | guided | asymmetric | 3.00 (5) | 8.00 (5) | 0.00 | 0.00794 | "
        "0.0238 |" in text
    )


@pytest.mark.parametrize(
    "started, finished, code",
    [
        ({"git_commit": "1234abcdef"}, {}, "1234abc"),  # a run finished before summary had code
        ({"git_commit": "1234abcdef", "git_dirty": False}, {"git_commit": "1234abcdef"}, "1234abc"),
        ({"git_commit": "1234abcdef", "git_dirty": True}, {}, "1234abc+dirty"),
        ({"git_commit": "1234abcdef"}, {"git_commit": "fedcba9876", "git_dirty": True},
         "1234abc>fedcba9+dirty"),
        ({}, {}, ""),
    ],
)  # fmt: skip
def test_runs_csv_names_the_code_that_started_and_finished_a_run(started, finished, code):
    from guided_rl.analysis.runs import _provenance

    config = {"_meta": {"system": {**started, "numpy": "2.4.6"}}}
    assert _provenance(config, {"code": finished}) == {"code": code, "stack": "numpy=2.4.6"}


def test_report_files(report):
    out = report.parent
    assert report.name == "report.md"
    for stem in ("RockSample-4-4", "Hopper"):
        for suffix in (".png", ".pdf"):
            path = out / "figures" / f"{stem}{suffix}"
            assert path.stat().st_size > 1024, path
    text = report.read_text()
    assert "figures/RockSample-4-4.png" in text
    row = next(
        line
        for line in text.splitlines()
        if line.startswith("| COPOS-guided |") and "30.50" in line
    )
    assert "30.50 ± 0.58 (3 seeds) | 11.83 ± 0.30" in row
    aggregate = pd.read_csv(out / "aggregate.csv")
    poi = aggregate[aggregate.statistic == "probability_of_improvement"].set_index("algorithm")
    assert poi.loc["COPOS", "estimate"] == 1.0  # guided 29.5+s beats partial 14.75+s
    # SAC: the unfinished guided run (last-40 mean 190) loses to both partial runs (~295).
    assert poi.loc["SAC", "estimate"] == pytest.approx(2 / 3)
    iqm_rows = aggregate[aggregate.statistic == "iqm"]
    assert set(zip(iqm_rows.algorithm, iqm_rows.regime)) == {
        ("COPOS", "full"),
        ("COPOS", "partial"),
        ("COPOS-guided", "guided"),
        ("SAC", "partial"),
        ("SAC-guided", "guided"),
    }
    assert ((iqm_rows.ci_low <= iqm_rows.estimate) & (iqm_rows.estimate <= iqm_rows.ci_high)).all()
    assert "min-max per task" in text
    # RockSample's cells against its reference values (the registry's, computed)
    assert "full-information optimum (exact) 22.41" in text
    assert "| COPOS-guided partial | 30.50 | +21.93 | +12.50 | +8.09 | none |" in text


def test_report_counts_the_seeds_that_ended_at_a_reference_value(tmp_path):
    """Two of three partial runs settle on RockSample's exit policy (8.57375 every episode);
    the report says so per cell, so a reader sees a bimodal cell for what it is."""
    exit_value = 10 * 0.95**3
    for seed, value in enumerate((exit_value, 13.0, exit_value)):
        make_run(
            tmp_path,
            f"p{seed}",
            ROCK,
            "copos",
            "partial",
            seed,
            returns=np.full(50, 1.0),
            discounted=np.full(50, value),
        )
    make_run(
        tmp_path,
        "g0",
        ROCK,
        "copos",
        "guided",
        0,
        returns=np.full(50, 1.0),
        discounted=np.full(50, exit_value + 0.01),
    )
    text = build_report([tmp_path], tmp_path / "out", n_boot=50).read_text()
    assert (
        "| COPOS partial | 10.05 | +1.48 | -7.95 | -12.36 | 2 of 3 leaving East at once |" in text
    )
    assert "| COPOS-guided partial | 8.58 | +0.01 | -9.42 | -13.83 | none |" in text


def test_two_point_reading_and_the_escape_count_by_hand():
    # the thesis's COPOS partial RockSample(4,4), 9.95 ± 0.28 over 50 seeds, trap 8.57375:
    # d = 1.37625, sd² = 0.28² · 50 = 3.92, share = d² / (d² + sd²), v = trap + d / share
    share, value = two_point_reading(9.95, 0.28, 50, 10 * 0.95**3)
    d2 = 1.37625**2
    assert share == pytest.approx(d2 / (d2 + 3.92))
    assert value == pytest.approx(10 * 0.95**3 + 1.37625 / share)
    assert (round(share, 3), round(value, 2)) == (0.326, 12.8)
    # mixing runs at the trap and at v with that share gives back the cell's mean and spread
    n_escaped = 10_000
    runs = np.r_[
        np.full(round(n_escaped * (1 - share) / share), 10 * 0.95**3), np.full(n_escaped, value)
    ]
    assert runs.mean() == pytest.approx(9.95, abs=1e-3)
    assert runs.std() == pytest.approx(0.28 * 50**0.5, abs=1e-3)
    assert two_point_reading(8.5, 0.2, 50, 10 * 0.95**3) == (
        0.0,
        pytest.approx(float("nan"), nan_ok=True),
    )
    # 0 of 9 under that share: (1 - share)^9; 3 of 3 under 0.5: 0.125
    assert escape_count_p(0, 9, share) == ("as few", pytest.approx((1 - share) ** 9))
    assert escape_count_p(3, 3, 0.5) == ("as many", pytest.approx(0.125))
    assert escape_count_p(2, 4, 0.5) == ("as many", pytest.approx(11 / 16))


def test_report_tests_each_cells_escapes_from_the_trap_against_the_thesis(tmp_path):
    """RockSample's exit policy is the task's trap: each cell's seeds that ended above it are
    counted and set against the thesis's cell read as a two-point mixture."""
    exit_value = 10 * 0.95**3
    partial = (exit_value, exit_value, exit_value - 0.02, 13.0)  # the third: near it, below
    for seed, value in enumerate(partial):
        make_run(
            tmp_path, f"p{seed}", ROCK, "copos", "partial", seed,
            returns=np.full(50, 1.0), discounted=np.full(50, value),
        )  # fmt: skip
    text = build_report([tmp_path], tmp_path / "out", n_boot=50).read_text()
    share, value = two_point_reading(9.95, 0.28, 50, exit_value)
    side, p = escape_count_p(1, 4, share)
    assert side == "as few" and 1 < 4 * share
    assert (
        f"| COPOS partial | 1 of 4 | {share:.2f} | {value:.2f} | {4 * share:.1f} | {p:.3g} (as few) |"
        in text
    )
    assert "Escaping the trap (leaving East at once, 8.57)" in text
    row = pd.read_csv(tmp_path / "out" / "escapes.csv").set_index("algorithm").loc["COPOS"]
    assert (row["seeds"], row["escaped"], row["side"]) == (4, 1, "as few")
    assert (row["thesis_share"], row["p"]) == (pytest.approx(share), pytest.approx(p))
    # a task without a trap has no such table
    make_run(
        tmp_path,
        "h",
        "guided_rl/Hopper-POMDP-v0",
        "copos",
        "partial",
        0,
        returns=np.full(50, 900.0),
    )
    text = build_report([tmp_path / "h"], tmp_path / "out2", n_boot=50).read_text()
    assert "Escaping the trap" not in text
    assert not (tmp_path / "out2" / "escapes.csv").exists()


def test_reference_values_follow_the_runs_rocksample_layout(tmp_path):
    """Runs on another layout are set against that layout's optimum, and not against the
    literature's POMDP value, which is known for the classic layout only."""
    from guided_rl.envs.rocksample import RockSampleEnv

    layout = {"rock_positions": [[1, 1], [0, 0], [2, 3], [1, 3]], "start": [0, 1]}
    folder = make_run(tmp_path, "other", ROCK, "copos", "full", 0, returns=np.full(50, 12.0))
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**config, "env_kwargs": layout}))
    optimum = RockSampleEnv(4, 4, **layout).full_information_value()
    assert abs(optimum - RockSampleEnv(4, 4).full_information_value()) > 0.1
    text = build_report([tmp_path], tmp_path / "out", n_boot=50).read_text()
    assert f"full-information optimum (exact) {optimum:.2f}" in text
    assert "best POMDP solutions" not in text

    # another cell of the same task on the classic layout: which layout's values? none
    make_run(tmp_path, "classic", ROCK, "trpo", "full", 0, returns=np.full(50, 12.0))
    text = build_report([tmp_path], tmp_path / "out2", n_boot=50).read_text()
    assert "Reference values: not given, the runs of RockSample(4,4) differ" in text


def test_a_students_curve_starts_after_its_teachers_steps(tmp_path):
    """The teacher's steps count in a student's budget, so its curve is drawn after them:
    otherwise a student of half the budget would look twice as sample-efficient."""
    from guided_rl.analysis.plots import task_curves

    folder = make_run(tmp_path, "student", ROCK, "trpo", "distill", 0, returns=np.arange(50.0))
    config = json.loads((folder / "config.json").read_text())
    config["_meta"]["teacher_steps"] = 1000
    (folder / "config.json").write_text(json.dumps(config))
    runset = load_runs([tmp_path])
    assert runset.runs["budget"].iloc[0] == 1000 + 5000
    grid = np.array([500.0, 1100.0, 6000.0])
    ((curves, _),) = task_curves(runset, "RockSample(4,4)", grid).values()
    assert np.isnan(curves[0, 0])  # the teacher's part of the budget: no student yet
    assert curves[0, 1] == 0.0 and curves[0, 2] == pytest.approx(np.mean(np.arange(10.0, 50.0)))


def test_unfinished_runs_flagged(report):
    text = report.read_text()
    assert "1 unfinished" in text
    assert "guided9" in text  # listed in the runs section
    table = pd.read_csv(report.parent / "tables.csv")
    cell = table[(table.task == "Hopper") & (table.algorithm == "SAC-guided")].iloc[0]
    assert (cell["n_seeds"], cell["n_unfinished"]) == (3, 1)


def test_every_run_listed_with_its_evaluation(tmp_path):
    """runs.csv and the report's run table carry each run's score, last evaluation and time."""
    done = make_run(
        tmp_path,
        "done",
        ROCK,
        "copos",
        "guided",
        1,
        returns=np.arange(50.0),
        discounted=np.arange(50.0) / 10,
    )
    summary = json.loads((done / "summary.json").read_text())
    (done / "summary.json").write_text(
        json.dumps({**summary, "wall_time_s": 90.0, "resumed_from_step": 3000})
    )
    config = json.loads((done / "config.json").read_text())
    system = {
        "git_commit": "1234abcdef",
        "mujoco": "3.1.6",
        "numpy": "1.26.4",
        "torch": "2.13.0+cpu",
    }
    config["_meta"] = {**config["_meta"], "system": system}
    (done / "config.json").write_text(json.dumps(config))
    # Two evaluations; only the last (step 400) counts, in the task's metric (discounted).
    (done / "eval.csv").write_text(
        "step,policy,episodes,mean_return,std_return,mean_discounted_return,mean_length\n"
        "200,deterministic,5,1.0,0.0,0.5,4.0\n200,stochastic,5,2.0,0.0,0.6,4.0\n"
        "400,deterministic,5,3.0,0.0,7.25,4.0\n400,stochastic,5,4.0,0.0,6.5,4.0\n"
    )
    make_run(
        tmp_path,
        "running",
        ROCK,
        "copos",
        "partial",
        0,
        returns=np.arange(10.0),
        finished=False,
        budget=5000,
    )
    report = build_report([tmp_path], tmp_path / "out", n_boot=50)
    runs = pd.read_csv(tmp_path / "out" / "runs.csv").set_index("seed")
    assert runs.loc[1, "path"] == "done"
    # where each seed came from travels with runs.csv (the run folders do not)
    assert runs.loc[1, "code"] == "1234abc"
    assert runs.loc[1, "stack"] == "mujoco=3.1.6 numpy=1.26.4 torch=2.13.0+cpu"
    assert pd.isna(runs.loc[0, "code"])  # config.json says nothing: empty
    assert runs.loc[1, "last40"] == pytest.approx(np.arange(10.0, 50.0).mean() / 10)
    assert (runs.loc[1, "eval_step"], runs.loc[1, "eval_deterministic"]) == (400, 7.25)
    assert runs.loc[1, "eval_stochastic"] == 6.5
    assert runs.loc[1, "wall_minutes"] == 1.5
    assert np.isnan(runs.loc[0, "eval_step"]) and not runs.loc[0, "finished"]
    text = report.read_text()
    assert (
        "| `done` | COPOS-guided | partial | 1 | 5000 | 50 | 2.950 | 7.250 / 6.500 (400) | "
        "1.5 (from step 3000) |" in text
    )
    assert "| `running` | COPOS | partial | 0 | ⚠ 1000 of 5000 | 10 |" in text


def test_corrupt_eval_names_the_file(tmp_path):
    run = make_run(tmp_path, "bad", HOPPER, "sac", "partial", 0, returns=np.arange(5.0))
    (run / "eval.csv").write_text(
        "step,policy,mean_return,mean_discounted_return\nx,deterministic,1,1\n"
    )
    with pytest.raises(ValueError, match=r"eval\.csv.*non-numeric 'step'"):
        load_runs([tmp_path])


def test_deterministic(tree, report):
    names = (
        "report.md",
        "tables.csv",
        "aggregate.csv",
        "runs.csv",
        "figures/Hopper.png",
        "figures/Hopper.pdf",
    )
    before = {name: (report.parent / name).read_bytes() for name in names}
    again = build_report([tree], report.parent, n_boot=200, seed=3)
    for name in names:
        assert (again.parent / name).read_bytes() == before[name], name


# --------------------------------------------------------------------------- errors
def test_corrupt_config_names_the_file(tmp_path):
    run = make_run(tmp_path, "bad", ROCK, "copos", "guided", 0, returns=np.arange(5.0))
    (run / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"bad.config\.json"):
        build_report([tmp_path], tmp_path / "out")
    (run / "config.json").write_text(json.dumps({"task": ROCK, "algo": "copos"}))
    with pytest.raises(ValueError, match=r"config\.json.*missing key"):
        load_runs([tmp_path])


def test_corrupt_episodes_names_the_file(tmp_path):
    run = make_run(tmp_path, "bad", HOPPER, "sac", "partial", 0, returns=np.arange(5.0))
    (run / "episodes.csv").write_text("step,return,discounted_return\n100,abc,1.0\n")
    with pytest.raises(ValueError, match=r"episodes\.csv"):
        load_runs([tmp_path])
    (run / "episodes.csv").write_text("")
    with pytest.raises(ValueError, match=r"episodes\.csv"):
        load_runs([tmp_path])


def test_no_runs_found(tmp_path):
    (tmp_path / "empty" / "deeper").mkdir(parents=True)
    (tmp_path / "empty" / "config.json").write_text("{}")  # config alone is not a run
    with pytest.raises(ValueError, match="no run folder"):
        build_report([tmp_path / "empty"], tmp_path / "out")
    with pytest.raises(ValueError, match="does not exist"):
        build_report([tmp_path / "missing"], tmp_path / "out")


def test_cli_report_finished_only(tmp_path, capsys):
    """`grl report --finished-only` leaves unfinished runs out of the tables."""
    from guided_rl.cli import main

    runs = tmp_path / "runs"
    for seed, finished in ((0, True), (1, False)):
        folder = runs / f"seed{seed}"
        folder.mkdir(parents=True)
        (folder / "config.json").write_text(
            json.dumps(
                {
                    "task": "guided_rl/RockSample-4-4-v0",
                    "algo": "trpo",
                    "regime": "partial",
                    "seed": seed,
                    "steps": 100,
                }
            )
        )
        rows = ["step,return,discounted_return,length,full_share,p_full"]
        rows += [f"{i},{v},{v},1,0.0,0.0" for i, v in enumerate([float(seed)] * 50, 1)]
        (folder / "episodes.csv").write_text("\n".join(rows) + "\n")
        if finished:
            (folder / "summary.json").write_text(json.dumps({"steps": 100}))
    assert main(["report", str(runs), "--out", str(tmp_path / "all"), "--n-boot", "50"]) == 0
    assert (
        main(
            [
                "report",
                str(runs),
                "--out",
                str(tmp_path / "done"),
                "--n-boot",
                "50",
                "--finished-only",
            ]
        )
        == 0
    )
    all_runs = pd.read_csv(tmp_path / "all" / "tables.csv")
    done = pd.read_csv(tmp_path / "done" / "tables.csv")
    pick = lambda t: t[(t.algorithm == "TRPO") & (t.observability == "partial")].iloc[0]  # noqa: E731
    assert pick(all_runs)["n_seeds"] == 2 and pick(done)["n_seeds"] == 1
    assert pick(done)["mean"] == 0.0


def test_runs_mixing_copos_modes_are_refused(tmp_path):
    for seed, mode in ((0, "safe"), (1, "faithful")):
        folder = tmp_path / f"seed{seed}"
        folder.mkdir()
        (folder / "config.json").write_text(
            json.dumps(
                {
                    "task": "guided_rl/RockSample-4-4-v0",
                    "algo": "copos",
                    "regime": "partial",
                    "seed": seed,
                    "steps": 10,
                    "algo_kwargs": {"mode": mode},
                }
            )
        )
        (folder / "episodes.csv").write_text(
            "step,return,discounted_return,length,full_share,p_full\n1,1.0,1.0,1,0.0,0.0\n"
        )
    with pytest.raises(ValueError, match=r'differ in algo_kwargs.mode \("faithful", "safe"\)'):
        load_runs([tmp_path])


@pytest.mark.parametrize(
    "change, named",
    [
        ({"algo_kwargs": {"baseline_style": "sb3"}}, "algo_kwargs.baseline_style"),
        ({"env_kwargs": {"layout_seed": 3}}, "env_kwargs.layout_seed"),
        ({"steps": 10000}, "steps (10000, 5000)"),
        ({"hide": "0,1"}, "hide"),
    ],
)
def test_a_cell_never_pools_runs_of_different_settings(tmp_path, change, named):
    """Two seeds of one cell that differ in what they learn from (another --set, another
    RockSample layout, another budget, other hidden dims) are not averaged into one number."""
    for seed in (0, 1):
        folder = make_run(tmp_path, f"s{seed}", ROCK, "trpo", "partial", seed, np.full(50, 9.0))
        if seed == 1:
            config = json.loads((folder / "config.json").read_text())
            (folder / "config.json").write_text(json.dumps({**config, **change}))
    with pytest.raises(ValueError, match="the runs of RockSample.4,4. / TRPO / partial differ in"):
        load_runs([tmp_path])
    with pytest.raises(ValueError, match=re.escape(named)):
        load_runs([tmp_path])


def test_runs_recorded_before_a_setting_existed_pool_with_its_default(tmp_path):
    """A config written before an option existed lacks it: such a run behaved as the
    option's default does, so it pools with runs that record the default."""
    for seed in (0, 1):
        folder = make_run(tmp_path, f"s{seed}", ROCK, "trpo", "partial", seed, np.full(50, 9.0))
        config = json.loads((folder / "config.json").read_text())
        if seed == 1:
            config.update(truncation="bootstrap", clear_history_on_reset=True, env_kwargs={})
        (folder / "config.json").write_text(json.dumps(config))
    assert len(load_runs([tmp_path]).runs) == 2


def test_a_numeric_variant_name_is_replaced_on_merge_not_duplicated(tmp_path):
    from guided_rl.analysis.summary import merge_summary, summary_rows

    make_run(tmp_path / "r", "s0", ROCK, "trpo", "partial", 0, np.full(50, 9.0))
    rows = summary_rows(load_runs([tmp_path / "r"]).runs, "2")
    merge_summary(tmp_path / "summary.csv", rows)
    merged = merge_summary(tmp_path / "summary.csv", rows)
    assert len(merged) == 1


def test_learning_curve_axes_clip_the_warm_up_only_when_it_would_flatten_the_rest():
    from guided_rl.analysis.plots import warmup_limits

    grid = np.linspace(0, 1000, 101)
    late = np.where(grid < 100, -80.0, 8.0 + grid / 500)  # -80 early, then 8..10
    low, high = warmup_limits(grid, [(late - 0.5, late + 0.5)])
    assert 7 < low < 7.7 and 10.5 <= high < 11  # the -80 of the warm-up is off the axis
    steady = 8.0 + grid / 500
    assert warmup_limits(grid, [(steady - 0.5, steady + 0.5)]) is None


def test_seeds_to_resolve_a_gap_and_when_none_can():
    z = sps.norm.ppf(0.975) + sps.norm.ppf(0.8)  # 2.80
    # Hopper PPO full: a gap of 386 against 1161.65 ± 75.75, seeds spread by 536.
    n = seeds_to_resolve(-386.19, 536.0, 75.75)
    assert n == np.ceil(536.0**2 / ((386.19 / z) ** 2 - 75.75**2)) == 22
    # With n seeds the test statistic reaches z; with one fewer it does not.
    assert 386.19 / np.sqrt(536.0**2 / n + 75.75**2) >= z
    assert 386.19 / np.sqrt(536.0**2 / (n - 1) + 75.75**2) < z
    # The thesis's own SE too large: 2.8 x 77.4 > 182, no number of seeds resolves it.
    assert np.isinf(seeds_to_resolve(-182.19, 547.0, 77.4))
    assert np.isnan(seeds_to_resolve(0.0, 547.0, 77.4))
    assert np.isnan(seeds_to_resolve(10.0, float("nan"), 77.4))


def test_a_reference_algorithm_s_partial_runs_are_faced_by_every_other_algorithm(tmp_path, capsys):
    """``--reference copos``: RecurrentPPO's partial and guided cells are also tested against
    COPOS's partial seeds (named in the row), in the same Holm family; a report without it
    keeps only the same-algorithm rows; an unknown reference is a one-line error."""
    from guided_rl.cli import main

    for seed in range(5):
        make_run(tmp_path, f"cp{seed}", ROCK, "copos", "partial", seed, [1.0 + seed] * 40)
        make_run(tmp_path, f"rp{seed}", ROCK, "recurrentppo", "partial", seed, [6.0 + seed] * 40)
        make_run(tmp_path, f"rg{seed}", ROCK, "recurrentppo", "guided", seed, [0.5 + seed] * 40)
    path = build_report([tmp_path], tmp_path / "report", n_boot=50, reference="COPOS")
    table = pd.read_csv(tmp_path / "report" / "against_partial.csv")
    rows = {(r.algorithm, r.method, r.against): r for r in table.itertuples()}
    assert set(rows) == {
        ("RecurrentPPO", "guided", "partial"),
        ("RecurrentPPO", "partial", "COPOS partial"),
        ("RecurrentPPO", "guided", "COPOS partial"),
    }
    memory = rows[("RecurrentPPO", "partial", "COPOS partial")]
    assert memory.p_improvement == 1.0 and memory.mann_whitney_p == pytest.approx(2 / 252)
    assert memory.holm_p == pytest.approx(3 * 2 / 252) and memory.verdict == "above"
    assert rows[("RecurrentPPO", "guided", "COPOS partial")].p_improvement < 0.5
    aggregate = pd.read_csv(tmp_path / "report" / "aggregate.csv")
    assert "partial>COPOS partial" in set(aggregate["regime"])
    text = path.read_text()
    assert "| RecurrentPPO | P(partial > COPOS partial) | 1.000 |" in text
    assert (
        "| RockSample(4,4) | RecurrentPPO | partial | 8.00 (5) | COPOS partial: 3.00 (5) |" in text
    )

    build_report([tmp_path], tmp_path / "plain", n_boot=50)
    plain = pd.read_csv(tmp_path / "plain" / "against_partial.csv")
    assert set(plain["against"]) == {"partial"} and len(plain) == 1

    out = tmp_path / "bad"
    assert main(["report", str(tmp_path), "--reference", "dqn", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--reference dqn: not an algorithm" in err[0]
    assert not out.exists()


def _played(folder: Path, rows: list[tuple[str, str, str, int, float]]) -> None:
    """Write ``grl_eval.csv`` rows ``(source, view, policy, episodes, mean)`` for ``folder``."""
    lines = ["step,source,view,policy,episodes,seed,metric,mean,stderr"]
    lines += [f"4000,{s},{v},{p},{n},14000,return,{m},0.5" for s, v, p, n, m in rows]
    (folder / "grl_eval.csv").write_text("\n".join(lines) + "\n")


def test_the_final_policy_played_by_grl_eval_is_reported_beside_the_last40(tmp_path):
    """Each finished run's latest ``grl eval`` of model.zip on the test view is its played
    score (a checkpoint's or another view's rows are diagnoses and do not count); the report
    shows it cell by cell beside the same seeds' last-40, tests it against partial with both
    policies in one Holm family, and the scores travel with runs.csv to a later report."""
    runs = tmp_path / "runs"
    for seed in range(3):
        partial = make_run(runs, f"p{seed}", HOPPER, "trpo", "partial", seed, [10.0 + seed] * 40)
        _played(
            partial,
            [
                ("model.zip", "test", "deterministic", 20, 99.0),  # superseded below
                ("model.zip", "test", "deterministic", 50, 1.0 + seed),
                ("model.zip", "test", "stochastic", 50, 5.0 + seed),
                ("checkpoint.pkl", "test", "deterministic", 50, 500.0),
                ("model.zip", "full", "deterministic", 50, 500.0),
            ],
        )
        guided = make_run(runs, f"g{seed}", HOPPER, "trpo", "guided", seed, [20.0 + seed] * 40)
        _played(
            guided,
            [
                ("model.zip", "test", "deterministic", 50, 11.0 + seed),
                ("model.zip", "test", "stochastic", 40 if seed == 2 else 50, 2.5 + 2 * seed),
            ],
        )
    make_run(runs, "p3", HOPPER, "trpo", "partial", 3, [13.0] * 40)  # finished, never played
    path = build_report([runs], tmp_path / "report", n_boot=50)
    table = pd.read_csv(tmp_path / "report" / "runs.csv").set_index(["algorithm", "seed"])
    assert table.loc[("TRPO", 0), "played_deterministic"] == 1.0  # the latest model.zip row
    assert table.loc[("TRPO", 1), "played_stochastic"] == 6.0
    assert table.loc[("TRPO", 0), "played_episodes"] == 50
    assert table.loc[("TRPO-guided", 2), "played_episodes"] == 40  # the fewer of the two
    assert np.isnan(table.loc[("TRPO", 3), "played_episodes"])
    played = pd.read_csv(tmp_path / "report" / "played.csv").set_index("policy")
    det, sto = played.loc["deterministic"], played.loc["stochastic"]
    assert det["mean"] == 12.0 and det["partial_mean"] == 2.0 and det["partial_seeds"] == 3
    assert det["p_improvement"] == 1.0 and sto["p_improvement"] == pytest.approx(2 / 9)
    want = sps.mannwhitneyu([2.5, 4.5, 6.5], [5.0, 6.0, 7.0], method="exact").pvalue
    assert sto["mann_whitney_p"] == pytest.approx(want)
    assert det["holm_p"] == pytest.approx(2 * det["mann_whitney_p"])  # one family of two
    text = path.read_text()
    assert (
        "| Hopper | TRPO | partial | 3 (4) | 50 | 2.00 ± 0.58 | 6.00 ± 0.58 | 11.00 ± 0.58 |"
        in text
    )
    assert "| Hopper | TRPO-guided | partial | 3 (3) | 40-50 | 12.00 ± 0.58 |" in text
    assert "| Hopper | TRPO | guided | deterministic | 12.00 (3) | 2.00 (3) | 1.00 | 0.1 |" in text
    # the played scores travel with runs.csv: a report of it alone shows the same section
    again = build_report(
        [], tmp_path / "again", n_boot=50, earlier=[tmp_path / "report" / "runs.csv"]
    )
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "again" / "played.csv"), played.reset_index()
    )
    assert "| Hopper | TRPO | partial | 3 (4) | 50 | 2.00 ± 0.58 |" in again.read_text()


def test_a_report_without_played_runs_has_no_played_section(report):
    assert "## The final policy, played" not in report.read_text()
    assert not (report.parent / "played.csv").exists()


def test_thesis_normalisation_keeps_its_scale_whatever_runs_a_report_holds(tmp_path, capsys):
    """``--normalise thesis`` scores a run against the range of the thesis's cells of its task
    (RockSample(4,4): 8.57 TRPO partial to 12.82 COPOS full), so one extreme run added to a
    report moves the min-max scale of every other run but not the thesis's; a task the thesis
    has no cell of is a one-line error before anything is written."""
    from guided_rl.analysis.report import aggregate_frame, normalised_scores, thesis_ranges
    from guided_rl.cli import main

    assert thesis_ranges(["RockSample(4,4)"]) == {"RockSample(4,4)": (8.57, 12.82)}
    for seed in range(3):
        make_run(tmp_path / "a", f"p{seed}", ROCK, "copos", "partial", seed, [8.57 + seed] * 40)
        make_run(tmp_path / "a", f"g{seed}", ROCK, "copos", "guided", seed, [10.0 + seed] * 40)
    make_run(tmp_path / "b", "collapse", ROCK, "recurrentppo", "partial", 0, [-100.0] * 40)

    def scores(paths, normalise):
        runs = normalised_scores(load_runs(paths), normalise)
        return runs[runs["algo"] == "copos"].set_index("path")["score"].sort_index()

    alone, joined = (
        scores([tmp_path / "a"], "thesis"),
        scores([tmp_path / "a", tmp_path / "b"], "thesis"),
    )
    pd.testing.assert_series_equal(alone, joined)
    last40 = load_runs([tmp_path / "a"]).runs.set_index("path")["last40"].sort_index()
    np.testing.assert_allclose(alone.to_numpy(), (last40.to_numpy() - 8.57) / (12.82 - 8.57))
    assert not np.allclose(scores([tmp_path / "a"], "runs"), scores([tmp_path], "runs"))
    aggregate = aggregate_frame(load_runs([tmp_path]), n_boot=50, normalise="thesis")
    iqm_rows = aggregate[aggregate["statistic"] == "iqm"]
    assert set(iqm_rows["normalisation"]) == {"thesis_range_per_task"}
    report = build_report([tmp_path], tmp_path / "report", n_boot=50, normalise="thesis")
    assert "`--normalise thesis`" in report.read_text()

    make_run(tmp_path / "c", "own", "acme/Thing-v0", "copos", "partial", 0, [1.0] * 40)
    out = tmp_path / "bad"
    assert main(["report", str(tmp_path / "c"), "--normalise", "thesis", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the thesis published no cell of acme/Thing" in err[0]
    assert not out.exists()
