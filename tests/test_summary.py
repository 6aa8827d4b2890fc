"""docs/results/summary.csv: one row per cell and variant, merged across reports."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from guided_rl.analysis import build_report
from guided_rl.analysis.summary import SUMMARY_COLUMNS, merge_summary, preset_mismatch
from guided_rl.cli import main
from guided_rl.experiments.presets import get_preset
from tests.test_analysis import make_run

RS = "guided_rl/RockSample-4-4-v0"


def _preset_run(root, name, algo, regime, seed, returns, budget=3_000_000, **changes):
    """A run folder whose config is exactly table4.6's (plus ``changes``)."""
    folder = make_run(root, name, RS, algo, regime, seed, returns, budget=budget)
    config = (
        get_preset("table4.6")
        .runs(seeds=1, seed_start=seed, tasks=[RS], algos=[algo], regimes=[regime])[0]
        .to_dict()
    )
    config.update(changes)
    (folder / "config.json").write_text(json.dumps(config))
    return folder


def test_preset_runs_are_recognised_and_deviations_named(tmp_path):
    config = get_preset("table4.6").runs(seeds=1, tasks=[RS], algos=["copos"], regimes=["partial"])[
        0
    ]
    data = config.to_dict()
    assert preset_mismatch(data) is None
    data["checkpoint_interval"] = 7  # bookkeeping only
    assert preset_mismatch(data) is None
    data["algo_kwargs"] = {**data["algo_kwargs"], "mode": "faithful"}
    assert "algo_kwargs" in preset_mismatch(data) and "faithful" in preset_mismatch(data)
    data = config.to_dict() | {"steps": 1000}
    assert "steps=1000" in preset_mismatch(data)


def test_a_run_of_another_default_class_is_no_preset_run():
    # RecurrentPPO's default baseline_style became "baselines" (ppo2's VecNormalize): a run
    # made with the same settings before then trained "fast", another algorithm
    config = get_preset("methods").runs(
        seeds=1, tasks=[RS], algos=["recurrentppo"], regimes=["partial"]
    )[0]
    data = config.to_dict() | {"_meta": {"baseline_style": "baselines"}}
    assert preset_mismatch(data) is None
    data["_meta"] = {"baseline_style": "fast"}
    assert preset_mismatch(data) == "baseline_style='fast' (preset 'baselines')"
    data["_meta"] = {}  # a run that recorded no style: its settings decide
    assert preset_mismatch(data) is None


def test_report_writes_and_merges_the_summary(tmp_path):
    runs = tmp_path / "runs"
    for seed, value in enumerate([8.0, 10.0, 12.0]):
        _preset_run(runs, f"copos-guided/seed{seed}", "copos", "guided", seed, np.full(50, value))
    _preset_run(runs, "trpo-partial/seed0", "trpo", "partial", 0, np.full(50, 8.5))
    summary = tmp_path / "summary.csv"
    # an earlier row of another cell is kept, and one of the same cell and variant replaced
    pd.DataFrame(
        [
            ["Hopper", "full", "COPOS", "preset", 2, 10**6, 1.0, 0.1, 1899.34, 81.8, "1 1"],
            ["RockSample(4,4)", "partial", "COPOS-guided", "preset", 1, 1, 0.0, 0.0, 0, 0, "0"],
        ],
        columns=SUMMARY_COLUMNS,
    ).to_csv(summary, index=False)
    build_report([runs], tmp_path / "report", n_boot=50, summary=summary)
    table = pd.read_csv(summary, dtype={"values": str})
    assert list(table.columns) == SUMMARY_COLUMNS
    assert len(table) == 3
    guided = table[table["algorithm"] == "COPOS-guided"].iloc[0]
    assert guided["seeds"] == 3 and guided["mean"] == pytest.approx(10.0)
    assert guided["se"] == pytest.approx(np.std([8, 10, 12], ddof=1) / np.sqrt(3))
    assert guided["values"] == "8 10 12" and guided["steps"] == 5000
    assert guided["observability"] == "partial" and guided["thesis_mean"] == pytest.approx(11.83)
    assert table[table["algorithm"] == "COPOS"]["task"].tolist() == ["Hopper"]


def test_a_non_preset_run_needs_a_variant_name(tmp_path, capsys):
    runs = tmp_path / "runs"
    _preset_run(
        runs,
        "copos-partial/seed0",
        "copos",
        "partial",
        0,
        np.full(50, 7.0),
        algo_kwargs={"mode": "faithful", "n_steps": 1000},
    )
    summary = tmp_path / "summary.csv"
    argv = [
        "report",
        str(runs),
        "--out",
        str(tmp_path / "r"),
        "--n-boot",
        "20",
        "--summary",
        str(summary),
    ]
    assert main(argv) == 2
    assert "not a preset run" in capsys.readouterr().err
    assert not summary.exists() and not (tmp_path / "r").exists()  # nothing written
    assert main([*argv, "--variant", "faithful"]) == 0
    assert pd.read_csv(summary)["variant"].tolist() == ["faithful"]


def test_summary_from_earlier_runs_csv_per_algorithm(tmp_path):
    runs_csv = tmp_path / "runs.csv"
    pd.DataFrame(
        {
            "task": ["Hopper"] * 3,
            "algorithm": ["TRPO", "TRPO", "COPOS"],
            "observability": ["partial"] * 3,
            "seed": [1, 0, 0],
            "finished": [True, True, False],
            "steps": [1e6, 1e6, 5e5],
            "last40": [900.0, 800.0, 100.0],
        }
    ).to_csv(runs_csv, index=False)
    out = tmp_path / "summary.csv"
    assert (
        main(
            [
                "summary",
                str(runs_csv),
                "--variant",
                "old",
                "--variant",
                "TRPO=sb3",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    table = pd.read_csv(out, dtype={"values": str})
    assert table["variant"].tolist() == ["sb3"]  # the unfinished COPOS run gives no cell
    assert table["values"].iloc[0] == "800 900"  # ordered by seed
    merge_summary(out, table)  # idempotent
    assert len(pd.read_csv(out)) == 1


def _runs_csv(path, seeds, last40):
    pd.DataFrame(
        {
            "task": "Hopper", "algorithm": "PPO", "observability": "full", "seed": seeds,
            "finished": True, "steps": 1e6, "last40": last40,
        }
    ).to_csv(path, index=False)  # fmt: skip
    return str(path)


def test_summary_combines_the_seeds_of_several_reports_and_refuses_a_seed_twice(tmp_path, capsys):
    first = _runs_csv(tmp_path / "first.csv", [0, 1, 2, 3], [677.0, 874.0, 785.0, 696.0])
    later = _runs_csv(tmp_path / "later.csv", [4], [700.0])
    out = tmp_path / "summary.csv"
    assert main(["summary", first, later, "--variant", "preset", "--out", str(out)]) == 0
    row = pd.read_csv(out, dtype={"values": str}).iloc[0]
    assert row["seeds"] == 5 and row["values"] == "677 874 785 696 700"
    assert row["mean"] == pytest.approx(np.mean([677, 874, 785, 696, 700]))

    again = _runs_csv(tmp_path / "again.csv", [3, 5], [1.0, 2.0])
    before = out.read_text()
    assert main(["summary", first, again, "--variant", "preset", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Hopper PPO full: seed 3 is in" in err[0]
    assert "first.csv" in err[0] and "again.csv" in err[0]
    assert out.read_text() == before  # nothing written

    (tmp_path / "not-runs.csv").write_text("task,seed\nHopper,0\n")
    assert (
        main(["summary", str(tmp_path / "not-runs.csv"), "--variant", "x", "--out", str(out)]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a report's runs.csv (lacks algorithm" in err[0]
    assert out.read_text() == before


def _summary_file(tmp_path, rows):
    frame = pd.DataFrame(rows, columns=SUMMARY_COLUMNS)
    path = tmp_path / "summary.csv"
    frame.to_csv(path, index=False)
    return path


def _cell(observability, algorithm, variant, seeds, mean, se, thesis_mean, thesis_se):
    """A Hopper row of a summary.csv."""
    return dict(
        task="Hopper", observability=observability, algorithm=algorithm, variant=variant,
        seeds=seeds, steps=1_000_000, mean=mean, se=se, thesis_mean=thesis_mean,
        thesis_se=thesis_se, values="",
    )  # fmt: skip


def test_compare_tests_each_cell_against_the_thesis(tmp_path, capsys):
    from scipy import stats as sps

    nan = float("nan")
    path = _summary_file(
        tmp_path,
        [
            # Hopper COPOS-guided: far below the thesis's 2219.61 ± 83.34 (50 seeds).
            _cell("partial", "COPOS-guided", "preset", 5, 835.87, 231.41, 2219.61, 83.34),
            # Hopper COPOS full: within the thesis's spread.
            _cell("full", "COPOS", "preset", 4, 1845.82, 310.92, 1899.34, 81.80),
            _cell("full", "PPO", "preset", 1, 676.9, nan, 1161.65, 75.75),
            # Every seed at the exit policy: the test takes our mean as exact, and says so.
            _cell("partial", "TRPO", "preset", 4, 8.57, 0.0, 1038.55, 12.95),
            # No thesis cell: left out of the comparison.
            _cell("partial", "COPOS", "asymmetric", 5, 1.0, 0.1, nan, nan),
        ],
    )
    csv = tmp_path / "compare.csv"
    assert main(["compare", str(path), "--csv", str(csv)]) == 0
    out = capsys.readouterr().out
    table = pd.read_csv(csv)
    assert table[table.algorithm == "TRPO"].iloc[0]["verdict"] == "below (our seeds all equal)"
    assert len(table) == 4 and "asymmetric" not in set(table["variant"])
    guided = table[table.algorithm == "COPOS-guided"].iloc[0]
    want = sps.ttest_ind_from_stats(
        835.87, 231.41 * np.sqrt(5), 5, 2219.61, 83.34 * np.sqrt(50), 50, equal_var=False
    )
    assert guided["welch_p"] == pytest.approx(want.pvalue) and guided["verdict"] == "below"
    assert table[table.algorithm == "COPOS"].iloc[0]["verdict"] == "n.s."
    ppo = table[table.algorithm == "PPO"].iloc[0]
    assert ppo["verdict"] == "1 seed" and np.isnan(ppo["welch_p"])
    # 80% power at the 5% level for the gap 484.75, seeds spread as the thesis's (535.6)
    z = sps.norm.ppf(0.975) + sps.norm.ppf(0.8)
    sd = 75.75 * np.sqrt(50)
    assert ppo["seeds_to_resolve"] == np.ceil(sd**2 / ((484.75 / z) ** 2 - 75.75**2)) == 12
    assert np.isinf(table[table.algorithm == "COPOS"].iloc[0]["seeds_to_resolve"])
    assert ppo["thesis_z"] == pytest.approx((676.9 - 1161.65) / (75.75 * np.sqrt(50)))
    assert "| Hopper | partial | COPOS-guided | preset | 835.87 ± 231.41 (5) |" in out


def test_compare_refuses_an_unknown_variant_and_a_file_that_is_not_a_summary(tmp_path, capsys):
    path = _summary_file(tmp_path, [])
    assert main(["compare", str(path), "--variant", "nope"]) == 2
    assert "has variant nope (it has none)" in capsys.readouterr().err
    bad = tmp_path / "other.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["compare", str(bad)]) == 2
    assert "is not a summary" in capsys.readouterr().err
