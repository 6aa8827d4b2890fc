"""Reports across machines: an earlier report's runs.csv joins a report (``--earlier``)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from guided_rl.analysis import build_report
from guided_rl.cli import main
from tests.test_analysis import HOPPER, ROCK, make_run
from tests.test_summary import _preset_run


def _runs(root, seeds, offset=0.0):
    """COPOS partial and guided Hopper runs of ``seeds``, each with its own level of return."""
    for seed in seeds:
        for regime, level in (("partial", 100.0), ("guided", 150.0)):
            returns = level + 10.0 * seed + offset + np.arange(60.0)
            make_run(root, f"{regime}-{seed}", HOPPER, "copos", regime, seed, returns)
    return root


def test_a_report_with_an_earlier_runs_csv_has_the_numbers_of_one_report_of_all_runs(tmp_path):
    first = _runs(tmp_path / "first", [0, 1, 2])
    later = _runs(tmp_path / "later", [3, 4])
    build_report([first], tmp_path / "report-first", n_boot=50)
    earlier = tmp_path / "report-first" / "runs.csv"

    build_report([later], tmp_path / "joined", n_boot=50, earlier=[earlier])
    build_report([first, later], tmp_path / "all", n_boot=50)
    for name in ("tables.csv", "aggregate.csv"):
        joined = pd.read_csv(tmp_path / "joined" / name)
        together = pd.read_csv(tmp_path / "all" / name)
        pd.testing.assert_frame_equal(joined, together)
    table = pd.read_csv(tmp_path / "joined" / "tables.csv").set_index("algorithm")
    assert table.loc["COPOS-guided", "n_seeds"] == 5

    runs = pd.read_csv(tmp_path / "joined" / "runs.csv")
    assert runs["path"].str.startswith(str(earlier)).sum() == 6  # the earlier runs name their file
    text = (tmp_path / "joined" / "report.md").read_text()
    assert "6 of these runs come from earlier reports" in text
    # the earlier report's runs.csv alone remakes its numbers
    build_report([], tmp_path / "again", n_boot=50, earlier=[earlier])
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "again" / "tables.csv"),
        pd.read_csv(tmp_path / "report-first" / "tables.csv"),
    )


def test_earlier_runs_are_refused_for_a_seed_twice_or_another_setting(tmp_path, capsys):
    first = _runs(tmp_path / "first", [0, 1])
    build_report([first], tmp_path / "report-first", n_boot=20)
    earlier = str(tmp_path / "report-first" / "runs.csv")

    # another run of seed 0 (another score) beside the earlier report's seed 0: refused
    again = _runs(tmp_path / "again", [0], offset=1.0)
    out = tmp_path / "twice"
    assert main(["report", str(again), "--earlier", earlier, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Hopper COPOS partial: seed 0 is in" in err[0] and earlier in err[0]
    assert not out.exists()

    # the same cells with another budget are another setting: one cell must not mix them
    other = tmp_path / "other"
    make_run(other, "partial-5", HOPPER, "copos", "partial", 5, np.arange(60.0), budget=9000)
    out = tmp_path / "mixed"
    assert main(["report", str(other), "--earlier", earlier, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the runs of Hopper / COPOS / partial differ in steps" in err
    assert not out.exists()

    assert main(["report", "--out", str(tmp_path / "none")]) == 2
    assert (
        "give run folders, or an earlier report's runs.csv with --earlier"
        in capsys.readouterr().err
    )


def test_an_earlier_run_called_preset_must_have_a_presets_setting(tmp_path, capsys):
    preset = tmp_path / "preset"
    _preset_run(preset, "p0", "copos", "partial", 0, np.arange(50.0) / 10)
    build_report([preset], tmp_path / "ok", n_boot=20, summary=tmp_path / "s.csv")
    earlier = tmp_path / "ok" / "runs.csv"
    rows = pd.read_csv(earlier)
    assert json.loads(rows["setting"].iloc[0])["task"] == ROCK

    # an earlier row whose recorded setting is not a preset's cannot be called preset
    setting = json.loads(rows["setting"].iloc[0])
    setting["algo_kwargs"] = {**setting["algo_kwargs"], "target_kl": 0.5}
    rows["setting"] = json.dumps(setting, sort_keys=True)
    rows.to_csv(tmp_path / "edited.csv", index=False)
    summary = tmp_path / "s2.csv"
    code = main(["report", "--earlier", str(tmp_path / "edited.csv"), "--out", str(tmp_path / "x"),
                 "--summary", str(summary)])  # fmt: skip
    assert code == 2
    assert "is not a preset run (algo_kwargs=" in capsys.readouterr().err
    assert not summary.exists()
    # named as a variant, it is reported
    assert main(["report", "--earlier", str(tmp_path / "edited.csv"), "--out", str(tmp_path / "x"),
                 "--summary", str(summary), "--variant", "kl-0.5"]) == 0  # fmt: skip
    assert pd.read_csv(summary)["variant"].tolist() == ["kl-0.5"]


def test_earlier_preset_runs_without_a_recorded_setting_are_named_as_unchecked(tmp_path):
    """A runs.csv older than the setting column cannot be checked against the presets: its
    runs stay in the summary, and the report says which file they came from."""
    preset = tmp_path / "preset"
    _preset_run(preset, "p0", "copos", "partial", 0, np.arange(50.0) / 10)
    build_report([preset], tmp_path / "ok", n_boot=20)
    rows = pd.read_csv(tmp_path / "ok" / "runs.csv")
    old = tmp_path / "old" / "runs.csv"
    old.parent.mkdir()
    rows.drop(columns=["setting"]).to_csv(old, index=False)
    build_report([], tmp_path / "checked", n_boot=20, earlier=[tmp_path / "ok" / "runs.csv"],
                 summary=tmp_path / "s1.csv")  # fmt: skip
    assert "not checked against the presets" not in (tmp_path / "checked" / "report.md").read_text()

    summary = tmp_path / "s2.csv"
    report = build_report([], tmp_path / "unchecked", n_boot=20, earlier=[old], summary=summary)
    text = report.read_text()
    assert "1 run summarised as variant `preset` was not checked against the presets: " \
        f"they come from `{old}`, older than the recorded setting" in text  # fmt: skip
    assert pd.read_csv(summary)["variant"].tolist() == ["preset"]


@pytest.mark.parametrize("columns", [["task", "seed"]])
def test_a_file_that_is_not_a_runs_csv_is_named(tmp_path, capsys, columns):
    bad = tmp_path / "notes.csv"
    pd.DataFrame({c: [1] for c in columns}).to_csv(bad, index=False)
    assert main(["report", "--earlier", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert f"{bad} is not a report's runs.csv (lacks algorithm" in capsys.readouterr().err


def test_the_aggregate_flags_a_comparison_with_another_budget_or_the_full_state(tmp_path):
    """P(method > partial) says when the method's runs had more steps (a teacher's on top)
    or when their scored episodes used the full state."""
    for seed in (0, 1):
        make_run(tmp_path, f"partial-{seed}", HOPPER, "copos", "partial", seed,
                 np.arange(60.0), budget=6000)  # fmt: skip
        student = make_run(tmp_path, f"distill-{seed}", HOPPER, "copos", "distill", seed,
                           np.arange(60.0) + 1, budget=6000)  # fmt: skip
        config = json.loads((student / "config.json").read_text())
        config["_meta"]["teacher_steps"] = 3000  # a given teacher's steps count in the budget
        (student / "config.json").write_text(json.dumps(config))
        episodes = pd.read_csv(student / "episodes.csv")
        episodes["full_share"] = 0.0 if seed == 0 else 0.25  # seed 1: a teacher still played
        episodes.to_csv(student / "episodes.csv", index=False)
    text = build_report([tmp_path], tmp_path / "report", n_boot=20).read_text()
    section = text[text.index("### Probability of improvement over partial") :]
    assert "P(distill > partial)" in section
    assert "⚠ Hopper COPOS-distill: budget 9000 against partial's 6000" in section
    assert (
        "⚠ Hopper COPOS-distill: the last 40 training episodes of 1 of 2 seeds used the full"
        in section
    )


def test_a_run_through_two_earlier_reports_is_listed_by_the_first_and_keeps_its_trail(tmp_path):
    build_report([_runs(tmp_path / "first", [0, 1])], tmp_path / "r1", n_boot=20)
    build_report(
        [_runs(tmp_path / "second", [2])],
        tmp_path / "r2",
        n_boot=20,
        earlier=[tmp_path / "r1" / "runs.csv"],
    )
    build_report(
        [_runs(tmp_path / "third", [3])],
        tmp_path / "r3",
        n_boot=20,
        earlier=[tmp_path / "r2" / "runs.csv"],
    )
    r1, r2 = (str(tmp_path / name / "runs.csv") for name in ("r1", "r2"))
    paths = pd.read_csv(tmp_path / "r3" / "runs.csv").set_index(["algorithm", "seed"])["path"]
    # runs.csv keeps every report a run came through, newest first
    assert paths[("COPOS", 0)] == f"{r2}: {r1}: partial-0"
    assert paths[("COPOS", 2)] == f"{r2}: partial-2"
    assert paths[("COPOS", 3)] == "partial-3"
    # the run table names the report that first listed the folder (the one with its curves)
    text = (tmp_path / "r3" / "report.md").read_text()
    assert f"| `{r1}: partial-0` |" in text and f"| `{r2}: partial-2` |" in text
    assert f"{r2}: {r1}" not in text


def test_an_earlier_row_that_is_a_run_folder_here_counts_once_as_the_folder(tmp_path):
    """A report of run folders and of an earlier runs.csv that lists some of them (the same
    setting, episodes and score): each such seed counts once, as its folder, with its curve;
    the numbers are those of the earlier report's."""
    first = _runs(tmp_path / "first", [0, 1, 2])
    build_report([first], tmp_path / "report-first", n_boot=50)
    earlier = tmp_path / "report-first" / "runs.csv"
    here = [first / "partial-0", first / "guided-0"]  # two of the six folders are here
    build_report(here, tmp_path / "both", n_boot=50, earlier=[earlier])
    runs = pd.read_csv(tmp_path / "both" / "runs.csv")
    assert len(runs) == 6
    assert (~runs["path"].str.contains("runs.csv")).sum() == 2  # the two folders, not rows
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "both" / "tables.csv"),
        pd.read_csv(tmp_path / "report-first" / "tables.csv"),
    )
    text = (tmp_path / "both" / "report.md").read_text()
    assert "4 of these runs come from earlier reports" in text


def _task_curves(runset, task="Hopper"):
    """Each cell's per-seed curves (learning and entropy) of ``task`` on its figure's grid."""
    from guided_rl.analysis.plots import task_curves, task_grid

    grid = task_grid(runset, task)
    return {
        (source, *cell): data
        for source in ("episodes", "progress")
        for cell, (data, _) in task_curves(runset, task, grid, source).items()
    }


def test_the_curves_travel_with_runs_csv_so_a_report_made_elsewhere_draws_them(tmp_path):
    """A report stores its runs' curves beside runs.csv (curves.csv): a report made from that
    runs.csv alone, on a machine without the folders, draws the same curves (a student's
    after its teacher's steps too), and so does one made from that report's runs.csv."""
    from guided_rl.analysis.report import _no_runs
    from guided_rl.analysis.runs import add_earlier_runs, load_runs

    first = _runs(tmp_path / "first", [0, 1, 2])
    student = make_run(first, "distill-0", HOPPER, "copos", "distill", 0, 120.0 + np.arange(60.0))
    config = json.loads((student / "config.json").read_text())
    (student / "config.json").write_text(json.dumps(config | {"teacher_steps": 3000}))
    build_report([first], tmp_path / "r1", n_boot=50)
    build_report([], tmp_path / "r2", n_boot=50, earlier=[tmp_path / "r1" / "runs.csv"])
    build_report([], tmp_path / "r3", n_boot=50, earlier=[tmp_path / "r2" / "runs.csv"])

    folders = _task_curves(load_runs([first]))
    assert len(folders) == 6 and folders[("episodes", "partial", "COPOS-distill")].shape == (1, 200)
    for report in ("r2", "r3"):
        drawn = _task_curves(add_earlier_runs(_no_runs(), [tmp_path / report / "runs.csv"]))
        assert drawn.keys() == folders.keys()
        for cell, curves in folders.items():
            assert np.array_equal(np.isnan(drawn[cell]), np.isnan(curves)), cell
            np.testing.assert_allclose(drawn[cell], curves, rtol=1e-6, err_msg=str(cell))
        text = (tmp_path / report / "report.md").read_text()
        assert "in the curves all, as their reports' curves.csv stored them" in text
    # a student's curve begins after its teacher's steps, in the stored grid as in its folder
    student_curve = folders[("episodes", "partial", "COPOS-distill")][0]
    grid = np.linspace(0.0, 9000.0, 200)
    assert np.isnan(student_curve[grid < 3100]).all() and np.isfinite(student_curve[-1])

    # a runs.csv without its curves.csv (reports before it) joins the tables, not the figures
    (tmp_path / "r1" / "curves.csv").unlink()
    build_report([], tmp_path / "r4", n_boot=50, earlier=[tmp_path / "r1" / "runs.csv"])
    assert _task_curves(add_earlier_runs(_no_runs(), [tmp_path / "r1" / "runs.csv"])) == {}
    text = (tmp_path / "r4" / "report.md").read_text()
    assert "in the curves none (their reports stored no curves.csv)" in text
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "r4" / "tables.csv"), pd.read_csv(tmp_path / "r1" / "tables.csv")
    )


def test_the_report_names_the_variant_its_tables_cannot_show(tmp_path):
    """The tables name an algorithm as a preset's run would be named; a report that files some
    of its cells under another variant says which, so its reader is not misled."""
    runs = tmp_path / "runs"
    _preset_run(runs, "c0", "copos", "partial", 0, np.arange(50.0) / 10)
    _preset_run(runs, "t0", "trpo", "partial", 0, np.arange(50.0) / 20)
    summary = tmp_path / "summary.csv"
    text = build_report([runs], tmp_path / "r", n_boot=20, summary=summary,
                        variant=["preset", "TRPO=sb3"]).read_text()  # fmt: skip
    assert "Variants (summary.csv's `variant`; the tables name the algorithm only): " \
        "TRPO: `sb3`." in text  # fmt: skip
    assert "COPOS: `" not in text
    assert dict(pd.read_csv(summary)[["algorithm", "variant"]].values) == {
        "COPOS": "preset", "TRPO": "sb3"}  # fmt: skip
    plain = build_report([runs], tmp_path / "p", n_boot=20, summary=tmp_path / "s.csv").read_text()
    assert "Variants (" not in plain


def test_a_summary_the_report_cannot_write_is_refused_before_the_report(tmp_path, capsys):
    """A cell no --variant names, or a --summary file that is not a summary, is a one-line error
    before the report folder or the summary is written."""
    runs = tmp_path / "runs"
    _preset_run(runs, "c0", "copos", "partial", 0, np.arange(50.0) / 10)
    _preset_run(runs, "t0", "trpo", "partial", 0, np.arange(50.0) / 20)
    summary = tmp_path / "summary.csv"
    argv = ["report", str(runs), "--n-boot", "20", "--summary", str(summary)]
    assert main([*argv, "--out", str(tmp_path / "a"), "--variant", "TRPO=sb3"]) == 2
    assert "no --variant names the COPOS cells" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not summary.exists()
    summary.write_text("task,seed\nHopper,0\n")
    assert main([*argv, "--out", str(tmp_path / "b")]) == 2
    assert f"{summary} is not a summary (lacks observability" in capsys.readouterr().err
    assert not (tmp_path / "b").exists() and summary.read_text() == "task,seed\nHopper,0\n"
