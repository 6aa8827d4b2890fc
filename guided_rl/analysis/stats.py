"""Statistics of the report: pure numpy/scipy, every random draw from an explicit seed.

- Table cells (``docs/report.md``, "Statistics"): per seed the mean of its last 40 training
  episodes, then the mean over seeds +- the standard error ``std(ddof=1) / sqrt(n)``.
- Bands: percentile bootstrap 95% confidence interval of the mean over seeds.
- Aggregates across tasks, after Agarwal et al. (2021), "Deep RL at the edge of the statistical
  precipice" (rliable): the interquartile mean (IQM) of per-task normalised scores and the
  probability of improvement, both with stratified-bootstrap confidence intervals (seeds are
  resampled within each task, so every task keeps its number of runs).
- Against a published cell given as mean ± SE over n seeds (the thesis's tables): Welch's
  t-test from the two summaries, the gap in the published seed standard deviation, and how
  many seeds of ours would resolve the gap (``thesis_comparison``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy import stats as sps

__all__ = [
    "bootstrap_ci",
    "bootstrap_curve",
    "holm",
    "iqm",
    "last_n_mean",
    "mann_whitney_p",
    "mean_se",
    "minmax_normalise",
    "probability_of_improvement",
    "stratified_bootstrap_ci",
    "stratified_iqm",
    "stratified_probability_of_improvement",
    "seeds_to_resolve",
    "thesis_comparison",
    "welch_test",
]

N_BOOT = 2000
ALPHA = 0.05


def last_n_mean(values: Sequence[float] | np.ndarray, n: int = 40) -> float:
    """Mean of the last ``n`` values (all of them when fewer); NaN when there are none."""
    values = np.asarray(values, dtype=float)
    return float(values[-n:].mean()) if values.size else float("nan")


def mean_se(values: Sequence[float] | np.ndarray) -> tuple[float, float, int]:
    """``(mean, standard error, n)`` of the finite ``values``; SE = std(ddof=1) / sqrt(n).

    The SE is NaN for fewer than two values; the mean is NaN for none. Values that are all
    the same have exactly that mean and SE 0 (summing ten copies of 8.57375 and dividing
    leaves a rounding error of 1e-15 that the SE would report as a spread).
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return float("nan"), float("nan"), 0
    if np.all(x == x[0]):
        return float(x[0]), 0.0 if n > 1 else float("nan"), n
    se = float(x.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    return float(x.mean()), se, n


def _resample_indices(rng: np.random.Generator, n: int, n_boot: int) -> np.ndarray:
    # One draw of (n_boot, n) indices; every bootstrap here uses this helper so that a
    # direct computation with the same seed reproduces it exactly.
    return rng.integers(0, n, size=(n_boot, n))


def bootstrap_ci(
    values: Sequence[float] | np.ndarray, n_boot: int = N_BOOT, seed: int = 0, alpha: float = ALPHA
) -> tuple[float, float]:
    """Percentile bootstrap ``(low, high)`` ``1 - alpha`` confidence interval of the mean.

    Draws ``n_boot`` resamples of the finite values with replacement using
    ``numpy.random.default_rng(seed).integers(0, n, (n_boot, n))`` and returns the
    ``alpha/2`` and ``1 - alpha/2`` percentiles of the resample means. ``(nan, nan)`` without
    values; a single value (or identical values) gives a degenerate interval.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = x[_resample_indices(rng, x.size, n_boot)].mean(axis=1)
    low, high = np.percentile(means, [100 * alpha / 2, 100 * (1 - alpha / 2)])
    return float(low), float(high)


def bootstrap_curve(
    curves: np.ndarray, n_boot: int = N_BOOT, seed: int = 0, alpha: float = ALPHA
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and percentile-bootstrap band over seeds of curves on a common grid.

    Args:
        curves: ``(seeds, grid)`` array; NaN where a seed has no value (before its first or
            after its last logged point, e.g. an unfinished run).
        n_boot: bootstrap resamples, as in :func:`bootstrap_ci`.
        seed: seed of the resampling, as in :func:`bootstrap_ci`.
        alpha: one minus the band's coverage, as in :func:`bootstrap_ci`.

    Returns:
        ``(mean, low, high)`` arrays of length ``grid``: at each grid point the mean over the
        seeds that have a value there and the band of the mean. Seeds are resampled as whole
        curves (the same resample for every grid point), so where every seed has a value the
        band equals :func:`bootstrap_ci` of that column with the same seed.
    """
    x = np.atleast_2d(np.asarray(curves, dtype=float))
    n, grid = x.shape
    nan = np.full(grid, np.nan)
    if n == 0:
        return nan, nan.copy(), nan.copy()
    present = np.isfinite(x)
    count = present.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, np.where(present, x, 0.0).sum(axis=0) / count, np.nan)
    rng = np.random.default_rng(seed)
    idx = _resample_indices(rng, n, n_boot)
    # Resample counts per seed turn every bootstrap mean into one matrix product, which also
    # lets seeds without a value at a grid point drop out of that point's mean.
    weights = np.zeros((n_boot, n))
    np.add.at(weights, (np.arange(n_boot)[:, None], idx), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = (weights @ np.where(present, x, 0.0)) / (weights @ present.astype(float))
    low, high = nan.copy(), nan.copy()
    has = count > 0
    if has.any():
        with np.errstate(invalid="ignore"):
            q = np.nanpercentile(boot[:, has], [100 * alpha / 2, 100 * (1 - alpha / 2)], axis=0)
        low[has], high[has] = q[0], q[1]
    return mean, low, high


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of the values (``trim_mean(x, 0.25)``).

    This is rliable's IQM (Agarwal et al. 2021): scipy trims ``int(0.25 * n)`` values from each
    end, e.g. ``1..8`` -> mean of ``3, 4, 5, 6`` = 4.5. NaN without finite values.
    """
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    return float(sps.trim_mean(x, 0.25)) if x.size else float("nan")


def probability_of_improvement(
    x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray
) -> float:
    """``P(X > Y)`` of one task: the Mann-Whitney U statistic over ``len(x) * len(y)``.

    Every pair ``(x_i, y_j)`` counts 1 when ``x_i > y_j``, 1/2 when tied, 0 otherwise.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return float("nan")
    diff = x[:, None] - y[None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


# With tied values the Mann-Whitney test enumerates every split of the pooled values up to this
# many (a few seconds), and draws this many random splits beyond.
EXACT_SPLITS = 200_000
PERMUTATIONS = 50_000


def mann_whitney_p(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> float:
    """Two-sided p-value of the Mann-Whitney U test of ``x`` against ``y`` (finite values).

    Exact when no value ties (SciPy's exact distribution of U). With ties, the permutation
    distribution of U given the ties: over every split of the pooled values when there are at
    most :data:`EXACT_SPLITS` (10 seeds against 10: 184,756), else over :data:`PERMUTATIONS`
    random splits drawn from a fixed seed. Not the normal approximation:
    with RockSample's exit-policy seeds (16 of 20 tied) it gives 0.035 where the exact p is
    0.087. 1.0 when every value is the same (nothing tells the samples apart); NaN when a side
    is empty. With 5 seeds against 5 the smallest possible p is 2/252 = 0.0079.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return float("nan")
    both = np.concatenate([x, y])
    if np.all(both == both[0]):
        return 1.0
    if np.unique(both).size == both.size:
        return float(sps.mannwhitneyu(x, y, alternative="two-sided", method="exact").pvalue)
    return _permutation_mann_whitney_p(both, x.size)


def _permutation_mann_whitney_p(both: np.ndarray, n: int) -> float:
    """Two-sided p of the rank sum of the first ``n`` of ``both`` over the splits of ``both``
    into ``n`` and the rest (every split, or :data:`PERMUTATIONS` drawn from seed 0, counting
    the observed one as SciPy's ``permutation_test`` does): ``2·min(P(R ≥ r), P(R ≤ r))``,
    capped at 1. Ranks are averaged over ties and doubled, so that they are integers."""
    ranks = np.rint(2 * sps.rankdata(both)).astype(np.int64)
    observed = ranks[:n].sum()
    total = math.comb(both.size, n)
    if total <= EXACT_SPLITS:
        chosen = np.fromiter(
            itertools.chain.from_iterable(itertools.combinations(range(both.size), n)),
            dtype=np.int64,
            count=total * n,
        ).reshape(total, n)
        sums, extra = ranks[chosen].sum(axis=1), 0
    else:
        draws = np.random.default_rng(0).random((PERMUTATIONS, both.size))
        sums, extra = ranks[np.argsort(draws, axis=1)[:, :n]].sum(axis=1), 1
    greater = (np.sum(sums >= observed) + extra) / (sums.size + extra)
    less = (np.sum(sums <= observed) + extra) / (sums.size + extra)
    return float(min(1.0, 2 * min(greater, less)))


def holm(pvalues: Sequence[float] | np.ndarray) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values of one family of tests (NaN entries left out of the
    family and kept NaN): the k-th smallest of m is ``max over j <= k of (m - j + 1) p_(j)``,
    capped at 1. Reject at level a where the adjusted p is below a."""
    p = np.asarray(pvalues, dtype=float)
    adjusted = np.full(p.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(p))
    m = finite.size
    order = finite[np.argsort(p[finite], kind="stable")]
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, (m - rank) * p[index])
        adjusted[index] = min(1.0, running)
    return adjusted


def _poi_batch(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    # x: (n_boot, m), y: (n_boot, k) -> (n_boot,) probabilities of improvement.
    diff = x[:, :, None] - y[:, None, :]
    return ((diff > 0) + 0.5 * (diff == 0)).mean(axis=(1, 2))


def welch_test(
    mean: float, se: float, n: int, other_mean: float, other_se: float, other_n: int
) -> tuple[float, float, float]:
    """Welch's t-test of two means given only as ``mean, standard error, n`` each.

    ``t = (mean - other_mean) / sqrt(se^2 + other_se^2)``, degrees of freedom by
    Welch-Satterthwaite, two-sided p-value. This is what a reader can do with a table of
    "mean ± SE over n seeds" such as the thesis's. Returns ``(t, df, p)``, all NaN when
    either side has fewer than two seeds or a missing or non-positive-total SE.
    """
    values = (mean, se, other_mean, other_se)
    if n < 2 or other_n < 2 or not all(np.isfinite(values)):
        return float("nan"), float("nan"), float("nan")
    var, other_var = se**2, other_se**2
    if var + other_var <= 0:
        return float("nan"), float("nan"), float("nan")
    t = (mean - other_mean) / np.sqrt(var + other_var)
    df = (var + other_var) ** 2 / (var**2 / (n - 1) + other_var**2 / (other_n - 1))
    return float(t), float(df), float(2 * sps.t.sf(abs(t), df))


def seeds_to_resolve(
    gap: float, sd: float, other_se: float, alpha: float = ALPHA, power: float = 0.8
) -> float:
    """Seeds of ours that would detect a difference of ``gap`` from a mean known to
    ``± other_se``, with seeds spread by ``sd``: the smallest ``n`` with
    ``|gap| / sqrt(sd^2/n + other_se^2) >= z(1 - alpha/2) + z(power)`` (normal approximation).

    ``inf`` when even infinitely many seeds cannot (the other side's SE alone is too large),
    NaN when an input is missing or ``gap`` is 0.
    """
    if not all(np.isfinite((gap, sd, other_se))) or gap == 0 or sd <= 0:
        return float("nan")
    z = sps.norm.ppf(1 - alpha / 2) + sps.norm.ppf(power)
    room = (gap / z) ** 2 - other_se**2  # what our SE squared may be at most
    return float("inf") if room <= 0 else float(np.ceil(sd**2 / room))


def thesis_comparison(
    mean: float, se: float, n: int, thesis_mean: float, thesis_se: float, thesis_n: int
) -> dict[str, float]:
    """Our cell (mean, SE, seeds) against a published one: ``thesis_z`` (the gap in the
    published seed standard deviation, its SE times the square root of its seeds),
    ``welch_t``, ``welch_df``, ``welch_p`` (:func:`welch_test`) and ``seeds_to_resolve``
    (:func:`seeds_to_resolve` with our seeds spread as the published ones)."""
    sd = thesis_se * np.sqrt(thesis_n) if thesis_n else float("nan")
    gap = mean - thesis_mean
    t, df, p = welch_test(mean, se, n, thesis_mean, thesis_se, thesis_n)
    return {
        "thesis_z": float(gap / sd) if sd > 0 else float("nan"),
        "welch_t": t,
        "welch_df": df,
        "welch_p": p,
        "seeds_to_resolve": seeds_to_resolve(gap, sd, thesis_se),
    }


def two_point_reading(mean: float, se: float, n: int, trap: float) -> tuple[float, float]:
    """A published cell (mean ± SE over ``n`` seeds) read as a mixture of runs that settled at
    ``trap`` and runs that all reached one value ``v``: ``(share, v)``, the share of runs that
    escaped the trap and their value, from the cell's mean and its seed standard deviation
    ``sd = se·√n``. With ``d = mean − trap`` the mixture's mean is ``trap + share·(v − trap)``
    and its variance ``share·(1 − share)·(v − trap)²``, so ``share = d² / (d² + sd²)`` and
    ``v = trap + d / share``. A model, not a measurement: it is the least spread-out reading
    (every escaping run at one value); ``(0, nan)`` where the mean is not above the trap, NaN
    where an input is missing."""
    if not all(np.isfinite((mean, se, trap))) or not n:
        return float("nan"), float("nan")
    gap = mean - trap
    if gap <= 0:
        return 0.0, float("nan")
    sd2 = se**2 * n
    share = gap**2 / (gap**2 + sd2)
    return float(share), float(trap + gap / share)


def escape_count_p(escaped: int, seeds: int, share: float) -> tuple[str, float]:
    """How surprising ``escaped`` of ``seeds`` runs are if each escapes with ``share``:
    ``("as few", P(X ≤ escaped))`` when fewer than ``seeds·share`` escaped, else
    ``("as many", P(X ≥ escaped))``, X ~ Binomial(seeds, share) (one-sided, exact)."""
    if not np.isfinite(share) or seeds <= 0:
        return "", float("nan")
    if escaped < seeds * share:
        return "as few", float(sps.binom.cdf(escaped, seeds, share))
    return "as many", float(sps.binom.sf(escaped - 1, seeds, share))


def minmax_normalise(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """``(values - low) / (high - low)``; 0.5 everywhere when ``high == low``."""
    values = np.asarray(values, dtype=float)
    if not np.isfinite(high - low) or high == low:
        return np.full_like(values, 0.5)
    return (values - low) / (high - low)


def _finite_tasks(scores: Mapping[str, Sequence[float]]) -> dict[str, np.ndarray]:
    out = {}
    for task in sorted(scores):  # sorted: the draw order, hence the result, is fixed
        x = np.asarray(scores[task], dtype=float).ravel()
        x = x[np.isfinite(x)]
        if x.size:
            out[task] = x
    return out


def stratified_iqm(
    scores: Mapping[str, Sequence[float]], n_boot: int = N_BOOT, seed: int = 0, alpha: float = ALPHA
) -> tuple[float, float, float]:
    """IQM of all runs pooled over tasks with a stratified-bootstrap CI.

    Args:
        scores: task -> normalised score of each run (seed) of that task.

    Returns:
        ``(iqm, low, high)``: the IQM of the pooled scores and the percentile CI of the IQM
        over ``n_boot`` resamples that draw each task's runs with replacement within the task.
    """
    tasks = _finite_tasks(scores)
    if not tasks:
        return float("nan"), float("nan"), float("nan")
    point = iqm(np.concatenate(list(tasks.values())))
    rng = np.random.default_rng(seed)
    pooled = np.concatenate(
        [x[_resample_indices(rng, x.size, n_boot)] for x in tasks.values()], axis=1
    )
    boot = sps.trim_mean(pooled, 0.25, axis=1)
    low, high = np.percentile(boot, [100 * alpha / 2, 100 * (1 - alpha / 2)])
    return point, float(low), float(high)


def stratified_probability_of_improvement(
    x_scores: Mapping[str, Sequence[float]],
    y_scores: Mapping[str, Sequence[float]],
    n_boot: int = N_BOOT,
    seed: int = 0,
    alpha: float = ALPHA,
) -> tuple[float, float, float, list[str]]:
    """Average over tasks of ``P(X > Y)`` with a stratified-bootstrap CI.

    Only tasks where both ``x_scores`` and ``y_scores`` have runs count. Each bootstrap
    resample draws X's and Y's runs with replacement within every task, independently.

    Returns:
        ``(estimate, low, high, tasks)``; NaNs and no tasks when no task has both.
    """
    xs, ys = _finite_tasks(x_scores), _finite_tasks(y_scores)
    tasks = [t for t in xs if t in ys]
    if not tasks:
        return float("nan"), float("nan"), float("nan"), []
    point = float(np.mean([probability_of_improvement(xs[t], ys[t]) for t in tasks]))
    rng = np.random.default_rng(seed)
    boot = np.zeros(n_boot)
    for t in tasks:
        x, y = xs[t], ys[t]
        boot += _poi_batch(
            x[_resample_indices(rng, x.size, n_boot)], y[_resample_indices(rng, y.size, n_boot)]
        )
    boot /= len(tasks)
    low, high = np.percentile(boot, [100 * alpha / 2, 100 * (1 - alpha / 2)])
    return point, float(low), float(high), tasks


def stratified_bootstrap_ci(
    scores: Mapping[str, Sequence[float]],
    statistic=iqm,
    n_boot: int = N_BOOT,
    seed: int = 0,
    alpha: float = ALPHA,
) -> tuple[float, float, float]:
    """Any pooled ``statistic`` (default IQM) with a stratified-bootstrap percentile CI.

    Slower than :func:`stratified_iqm` (one call per resample) but general; for the IQM the
    two agree exactly with the same seed.
    """
    tasks = _finite_tasks(scores)
    if not tasks:
        return float("nan"), float("nan"), float("nan")
    point = float(statistic(np.concatenate(list(tasks.values()))))
    rng = np.random.default_rng(seed)
    pooled = np.concatenate(
        [x[_resample_indices(rng, x.size, n_boot)] for x in tasks.values()], axis=1
    )
    boot = np.array([statistic(row) for row in pooled])
    low, high = np.percentile(boot, [100 * alpha / 2, 100 * (1 - alpha / 2)])
    return point, float(low), float(high)
