"""The ``grl`` command line: train, sweep, report, eval, record, summary, compare, status, tasks,
methods, presets, demo."""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path
from typing import Any

from guided_rl.experiments.config import REGIMES, TrainConfig


def _parse_assignments(items: list[str] | None, flag: str) -> dict[str, Any]:
    """``["a=1", "b=xyz"]`` -> ``{"a": 1, "b": "xyz"}`` (values parsed as JSON when they can be)."""
    result: dict[str, Any] = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{flag} expects KEY=VALUE, got {item!r}")
        try:
            result[key] = json.loads(raw)
        except json.JSONDecodeError:
            result[key] = raw
    return result


# Options of a run that `grl train` and `grl sweep` share; they map 1:1 onto TrainConfig fields.
RUN_OPTIONS = {
    "n_envs": "vectorized environments per run (default 1; presets: 5 for COPOS and TRPO, each collecting batch/5 steps)",
    "checkpoint_interval": "steps between checkpoints (default 50000)",
    "eval_interval": "steps between evaluations on the test view (default 100000)",
    "eval_episodes": "episodes per evaluation and policy (default 5)",
}


def _add_run_options(p: argparse.ArgumentParser) -> None:
    for name, text in RUN_OPTIONS.items():
        p.add_argument("--" + name.replace("_", "-"), type=int, dest=name, help=text)
    p.add_argument(
        "--truncation",
        help="a time-limit cut: bootstrap (SB3, default) or terminal (the thesis's baselines)",
    )
    p.add_argument(
        "--schedule-end",
        type=float,
        dest="schedule_end",
        help="fraction of training where p_full reaches 0 (default 0.5; 2.0 ends at p_full 0.5)",
    )
    p.add_argument(
        "--hide",
        help="make a task of a fully observable env: hide these dims, e.g. 2-6 or 0,3,5-7",
    )
    p.add_argument(
        "--noise",
        type=float,
        help="make a task of a fully observable env: add N(0, NOISE^2) to its observation",
    )
    p.add_argument(
        "--state",
        action="store_const",
        const=True,
        help="make a task of an env with get_state() and state_space (POPGym): partial view "
        "[obs, zeros], full view [obs, state]",
    )
    p.add_argument(
        "--teacher",
        help="the distill regime: the folder of the teacher, a full run of the same task",
    )
    p.add_argument(
        "--tensorboard",
        action="store_const",
        const=True,
        help="also write SB3's and grl's scalars as TensorBoard events into RUN/tensorboard/",
    )
    p.add_argument(
        "--history-across-episodes",
        action="store_const",
        const=False,
        dest="clear_history_on_reset",
        help="keep the previous episode's frames at a reset (the original LunarLander-POMDP)",
    )


def _add_train(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train one run into a run folder",
        description="Train one agent on one task, regime and seed; write the run folder.",
    )
    p.add_argument("--config", help="JSON file with TrainConfig fields (flags override it)")
    p.add_argument("--task", help="task id, e.g. guided_rl/RockSample-4-4-v0 (see `grl tasks`)")
    p.add_argument("--algo", help="ppo, trpo, sac, copos or recurrentppo (an LSTM policy)")
    p.add_argument(
        "--regime", help=f"one of {', '.join(REGIMES)} (default guided; docs/methods.md)"
    )
    p.add_argument("--steps", type=int, help="training budget in environment steps")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--schedule", help="p_full shape: linear (default), exponential, cosine")
    p.add_argument(
        "--replay-mixing", dest="replay_mixing", help="guided SAC: step (thesis, default) or sample"
    )
    p.add_argument(
        "--history-length",
        type=int,
        dest="history_length",
        help="frames per observation (default: the task's, 5 for most)",
    )
    _add_run_options(p)
    p.add_argument(
        "--teacher-steps",
        type=int,
        help="the distill regime without --teacher: train the teacher first (a full run, "
        "into RUN/teacher) for this many steps; they count in the budget",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="algo_kwargs",
        help="override an algorithm hyperparameter, e.g. --set n_steps=512",
    )
    p.add_argument(
        "--env-set",
        action="append",
        metavar="KEY=VALUE",
        dest="env_kwargs",
        help="pass an option to the task, e.g. --env-set version=v4",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        dest="progress_bar",
        help="show a progress bar (default: when the terminal is interactive)",
    )
    p.add_argument("--out", required=True, help="run folder to create")


def _train(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.train import train

    data: dict[str, Any] = {}
    if args.config:
        data.update(TrainConfig.load(args.config).to_dict())
    for name in (
        "task",
        "algo",
        "regime",
        "steps",
        "seed",
        "schedule",
        "schedule_end",
        "replay_mixing",
        "truncation",
        "history_length",
        "clear_history_on_reset",
        "tensorboard",
        "hide",
        "noise",
        "state",
        "teacher",
        "teacher_steps",
        *RUN_OPTIONS,
    ):
        value = getattr(args, name)
        if value is not None:
            data[name] = value
    if args.progress_bar is not None:
        data["progress_bar"] = args.progress_bar
    elif "progress_bar" not in data:
        data["progress_bar"] = sys.stderr.isatty()
    data.setdefault("algo_kwargs", {}).update(_parse_assignments(args.algo_kwargs, "--set"))
    data.setdefault("env_kwargs", {}).update(_parse_assignments(args.env_kwargs, "--env-set"))
    for required in ("task", "algo"):
        if required not in data:
            raise ValueError(f"--{required} is required (or give it in --config)")
    config = TrainConfig.from_dict(data)
    from guided_rl.experiments.train import run_state

    state = run_state(args.out)
    if state == "finished":
        print(f"grl train: {args.out} already finished; nothing to do", file=sys.stderr)
    elif state == "resumable":
        print(f"grl train: resuming {args.out} from its last checkpoint", file=sys.stderr)
    summary = train(config, args.out, argv=["grl", *argv])
    print(json.dumps(summary, indent=2))
    return 0


def _add_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run tasks x algorithms x regimes x seeds, locally or on Ray",
        description="Run a preset (or a grid given by flags). Rerunning skips finished runs and "
        "resumes unfinished ones.",
    )
    p.add_argument("--preset", help="a thesis experiment (see `grl presets`)")
    p.add_argument(
        "--task",
        action="append",
        dest="tasks",
        help="task id (repeatable); with --preset: only these of its tasks",
    )
    p.add_argument("--algo", action="append", dest="algos", help="algorithm (repeatable)")
    p.add_argument(
        "--regime",
        action="append",
        dest="regimes",
        help="regime (repeatable); a method the preset has no cell of joins its partial cells",
    )
    p.add_argument("--seeds", type=int, help="seeds per cell (preset default: the thesis's)")
    p.add_argument("--seed-start", type=int, default=0, dest="seed_start")
    p.add_argument("--steps", type=int, help="budget per run (without --preset; required then)")
    p.add_argument(
        "--steps-scale",
        type=float,
        default=1.0,
        dest="steps_scale",
        help="scale every preset budget, e.g. 0.1 for a laptop run",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="algo_kwargs",
        help="override an algorithm hyperparameter in every run",
    )
    p.add_argument(
        "--env-set",
        action="append",
        metavar="KEY=VALUE",
        dest="env_kwargs",
        help="pass an option to every run's task, e.g. --env-set blind_fill=hold",
    )
    _add_run_options(p)
    p.add_argument(
        "--teacher-share",
        type=float,
        help="distill runs without --teacher: train each its own teacher first, for this share "
        "of the budget (the student gets the rest), e.g. 0.5",
    )
    p.add_argument(
        "--finished-in",
        action="append",
        metavar="RUNS_CSV",
        dest="finished_in",
        default=[],
        help="a report's runs.csv (repeatable): its finished runs are not trained again, e.g. "
        "the seeds an earlier machine ran (run folders do not travel; runs.csv does)",
    )
    p.add_argument("--workers", type=int, default=2, help="parallel runs (local backend)")
    p.add_argument("--backend", default="local", help="local (default) or ray")
    p.add_argument("--address", help="Ray cluster address host:port (default: start Ray here)")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="list the runs and their projected core-hours on this machine, then stop",
    )
    p.add_argument(
        "--no-cost", action="store_true", dest="no_cost", help="with --dry-run: only list"
    )
    p.add_argument("--remeasure", action="store_true", help="with --dry-run: measure rates anew")
    p.add_argument("--out", required=True, help="folder of the sweep")


def _sweep(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.presets import distill_budget, get_preset, teacher_folder
    from guided_rl.experiments.sweep import plan, run_sweep

    teacher = args.teacher  # a template: each distill run gets its own seed's teacher
    overrides: dict[str, Any] = {}
    if args.algo_kwargs:
        overrides["algo_kwargs"] = _parse_assignments(args.algo_kwargs, "--set")
    if args.env_kwargs:
        overrides["env_kwargs"] = _parse_assignments(args.env_kwargs, "--env-set")
    for name in (
        *RUN_OPTIONS,
        "truncation",
        "clear_history_on_reset",
        "tensorboard",
        "hide",
        "noise",
        "state",
        "schedule_end",
    ):
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    if args.seeds is not None and args.seeds < 1:
        raise ValueError(f"--seeds must be a positive integer, got {args.seeds}")
    if args.seed_start < 0:
        raise ValueError(f"--seed-start must be >= 0, got {args.seed_start}")
    if args.preset:
        if args.steps is not None:
            raise ValueError("use --steps-scale with --preset (budgets come from the preset)")
        configs = get_preset(args.preset).runs(
            seeds=args.seeds,
            steps_scale=args.steps_scale,
            seed_start=args.seed_start,
            tasks=args.tasks,
            algos=args.algos,
            regimes=args.regimes,
            teacher=teacher,
            teacher_share=args.teacher_share,
            **overrides,
        )
    else:
        if not (args.tasks and args.algos and args.steps):
            raise ValueError("without --preset, give --task, --algo and --steps")
        if args.steps_scale != 1.0:
            raise ValueError(
                "--steps-scale scales a preset's budgets; without --preset use --steps"
            )
        configs = [
            TrainConfig(
                task=t,
                algo=a,
                regime=r,
                seed=s,
                teacher=teacher_folder(teacher, r, t, a, s),
                **distill_budget(r, args.steps, args.teacher_share),
                **overrides,
            )
            for t in args.tasks
            for a in args.algos
            for r in (args.regimes or ["guided"])
            for s in range(args.seed_start, args.seed_start + (args.seeds or 1))
        ]
    if args.dry_run:
        return _dry_run(plan(configs, Path(args.out)), args)
    status = run_sweep(
        configs,
        args.out,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        finished_in=args.finished_in,
    )
    return 0 if all(s == "finished" for s in status.values()) else 1


def _dry_run(runs, args: argparse.Namespace) -> int:
    """List a sweep's runs and project its cost from rates measured on this machine."""
    from guided_rl.experiments.cost import project, steps_to_train
    from guided_rl.experiments.sweep import finished_elsewhere

    elsewhere = finished_elsewhere(runs, args.finished_in)
    for run in runs:
        if run.name in elsewhere:
            print(f"{run.name}  finished in {elsewhere[run.name]}")
    runs = [run for run in runs if run.name not in elsewhere]
    todo = [(run, steps_to_train(run.config, run.out)) for run in runs]
    for run, steps in todo:
        taught = run.config.teacher_steps
        teacher = f" (+{taught} teacher)" if taught else ""
        left = "" if steps == run.config.steps_with_own_teacher else f"  ({steps} to train)"
        print(f"{run.name}  steps={run.config.steps}{teacher}{left}  -> {run.out}")
    if args.no_cost:
        return 0
    pending = [(run.config, steps) for run, steps in todo if steps > 0]
    cost = project(pending, remeasure=args.remeasure, echo=lambda m: print(m, flush=True))
    print(f"{len(runs)} runs, {len(pending)} to train")
    for key, rate in cost.rates.items():
        setting = json.loads(key)
        print(
            f"  {setting['task']} {setting['algo']} {setting['regime']}: {rate:,.0f} steps/s"
            f" on one core, {cost.runs[key]} run(s)"
        )
    print(
        f"projected cost: {cost.core_hours:.3g} core-hours, about "
        f"{cost.wall_hours(args.workers):.3g} h with --workers {args.workers} on this machine "
        f"({os.cpu_count()} cores; evaluations and checkpoints not counted)"
    )
    return 0


def _presets(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.presets import PRESETS

    for preset in PRESETS.values():
        runs = preset.runs()
        total_steps = sum(c.steps_with_own_teacher for c in runs)
        print(
            f"{preset.name:<10} {len(runs):>5} runs, {total_steps / 1e9:.2f}G steps  "
            f"{preset.description}"
        )
    return 0


def _add_report(sub) -> None:
    p = sub.add_parser(
        "report",
        help="tables, curves and statistics from run folders",
        description="Per-task tables next to the thesis's values, learning and "
        "entropy curves, aggregate statistics, a Markdown report.",
    )
    p.add_argument("runs", nargs="*", help="run folders or folders containing runs")
    p.add_argument(
        "--earlier",
        action="append",
        default=[],
        metavar="RUNS_CSV",
        help="an earlier report's runs.csv (repeatable) whose run folders are not here: its "
        "finished runs join the tables and statistics, and the figures where its report "
        "stored their curves (curves.csv beside it)",
    )
    p.add_argument("--out", required=True, help="folder for the report")
    p.add_argument("--n-boot", type=int, default=2000, dest="n_boot", help="bootstrap samples")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument(
        "--finished-only",
        action="store_true",
        help="leave out unfinished runs (by default they are included and flagged)",
    )
    p.add_argument(
        "--summary",
        help="merge the finished cells into this summary.csv (e.g. docs/results/summary.csv)",
    )
    p.add_argument(
        "--variant",
        action="append",
        help="the cells' variant in --summary: preset (default; those runs must be a preset's), "
        "a short name such as faithful, or ALGORITHM=NAME (repeatable), e.g. TRPO=sb3",
    )
    p.add_argument(
        "--reference",
        metavar="ALGO",
        help="an algorithm (e.g. copos) whose partial runs every other algorithm's partial "
        "runs and methods face too, in P(X > Y) and the tests against partial",
    )
    p.add_argument(
        "--normalise",
        choices=("runs", "thesis"),
        default="runs",
        help="how the aggregate's IQM puts tasks on one scale: runs (default; min-max over the "
        "report's runs of each task, so it moves with the runs a report holds) or thesis "
        "(0 = the thesis's worst cell of the task, 1 = its best: one scale in every report)",
    )


def _report(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.analysis.report import build_report

    runs = args.runs
    if not runs and not args.earlier:
        raise ValueError("give run folders, or an earlier report's runs.csv with --earlier")
    if args.finished_only and runs:
        from guided_rl.analysis.runs import find_runs

        runs = [r for r in find_runs(args.runs) if (Path(r) / "summary.json").exists()]
        if not runs:
            raise ValueError(f"no finished run under {', '.join(args.runs)}")
    path = build_report(
        runs,
        args.out,
        n_boot=args.n_boot,
        seed=args.seed,
        summary=args.summary,
        variant=args.variant or ["preset"],
        earlier=args.earlier,
        reference=args.reference,
        normalise=args.normalise,
    )
    print(f"grl report: wrote {path}" + (f" and {args.summary}" if args.summary else ""))
    return 0


def _summary(args: argparse.Namespace, argv: list[str]) -> int:
    import pandas as pd

    from guided_rl.analysis.runs import read_runs_csv
    from guided_rl.analysis.summary import (
        SUMMARY_INPUT_COLUMNS,
        merge_summary,
        parse_variants,
        summary_rows,
    )

    frames = [
        read_runs_csv(name, required=SUMMARY_INPUT_COLUMNS).assign(source=name)
        for name in args.runs_csv
    ]
    merged = merge_summary(args.out, summary_rows(pd.concat(frames), parse_variants(args.variant)))
    print(f"grl summary: {args.out} has {len(merged)} cells")
    return 0


def _compare(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.analysis.summary import against_thesis, against_thesis_markdown, read_summary

    table = read_summary(args.summary)
    if args.variant:
        unknown = sorted(set(args.variant) - set(table["variant"]))
        if unknown:
            raise ValueError(
                f"no cell of {args.summary} has variant {', '.join(unknown)} "
                f"(it has {', '.join(sorted(set(table['variant']))) or 'none'})"
            )
        table = table[table["variant"].isin(args.variant)]
    compared = against_thesis(table)
    if compared.empty:
        raise ValueError(f"no cell of {args.summary} has a thesis value to compare with")
    text = against_thesis_markdown(compared)
    if args.csv:
        compared.to_csv(args.csv, index=False)
    print(text, end="")
    return 0


def _add_playback_options(
    p: argparse.ArgumentParser, episodes: int, episodes_help: str, many: bool = False
) -> None:
    """What ``grl eval`` and ``grl record`` share: the run (``many``: one or more run
    folders or folders of runs), how many episodes, the view, the seed."""
    from guided_rl.experiments.loading import VIEWS

    if many:
        p.add_argument("run", nargs="+", help="run folders, or folders of runs (a sweep's --out)")
    else:
        p.add_argument("run", help="run folder")
    p.add_argument("--episodes", type=int, default=episodes, help=episodes_help)
    p.add_argument(
        "--view",
        default="test",
        choices=VIEWS,
        help="test (default: partial, flag 0; full for the full regime), or full for diagnosis",
    )
    p.add_argument("--seed", type=int, help="first episode seed (default: the run's own)")


def _add_eval(sub) -> None:
    p = sub.add_parser(
        "eval",
        help="evaluate a trained run on its test view",
        description="Play episodes of a run's trained policy (model.zip, or the last checkpoint "
        "of a run still training), deterministic and stochastic, on the seeds of the run's own "
        "evaluations; print mean ± standard error of the task's metric (the discounted return "
        "for RockSample) and append the rows to RUN/grl_eval.csv, where grl report finds them. "
        "A folder that holds runs (a sweep's) plays each finished run under it that has not "
        "been played so (same model, episodes, view and seed).",
    )
    _add_playback_options(p, 20, "episodes per policy (default 20)", many=True)


def _runs_to_eval(paths: list[str]) -> list[tuple[Path, bool]]:
    """``(run folder, named)`` for every run ``grl eval`` is given: a run folder itself
    (``named``: played whatever it holds), or each finished run (``model.zip``) under a
    folder of runs. Refused, naming the path, before anything is played."""
    from guided_rl.analysis.runs import find_runs

    runs: list[tuple[Path, bool]] = []
    for raw in paths:
        path = Path(raw)
        if (path / "config.json").is_file():
            runs.append((path, True))
            continue
        found = [(run, False) for run in find_runs(path) if (run / "model.zip").is_file()]
        if not found:
            raise ValueError(f"{path} holds no finished run (no model.zip under it)")
        runs += found
    return runs


def _eval(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.loading import (
        EVAL_CSV,
        append_rows,
        check_episodes,
        evaluate_run,
        load,
        was_played,
    )

    check_episodes(args.episodes)
    # every run loads before one is played: a bad folder among them writes nothing
    runs = [(load(path), named) for path, named in _runs_to_eval(args.run)]
    skipped = 0
    for run, named in runs:
        if not named and was_played(run, args.episodes, args.view, args.seed):
            skipped += 1
            continue
        rows = evaluate_run(run, episodes=args.episodes, view=args.view, seed=args.seed)
        print(
            f"grl eval: {run.path} at step {run.step} ({run.source}), {args.view} view, "
            f"{args.episodes} episodes from seed {rows[0]['seed']}, metric {run.metric}"
        )
        for row in rows:
            print(f"  {row['policy']:<13} {row['mean']:.3f} ± {row['stderr']:.3f}")
        append_rows(run.path / EVAL_CSV, rows)
    if skipped:
        print(f"grl eval: {skipped} of {len(runs)} run(s) already played so (grl_eval.csv)")
    return 0


def _add_imitation(sub) -> None:
    p = sub.add_parser(
        "imitation",
        help="how closely a distill student follows its teacher, where the view hides and not",
        description="Play deterministic test episodes of a distill run's student and label each "
        "step with its teacher's action on the full history (never executed); print the gap "
        "(mean squared action difference and the share of the teacher's action variance the "
        "student reproduces, or the share of differing discrete actions) on the steps whose "
        "partial view equals the full view and on those where it hides something "
        "(docs/methods.md, distill).",
    )
    p.add_argument("run", help="a distill run folder (its teacher: --teacher or its teacher/)")
    p.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    p.add_argument("--seed", type=int, help="first episode seed (default: the run's own)")
    p.add_argument(
        "--csv", help="also write one row per step (episode, step, hidden, both actions) here"
    )


def _imitation(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.imitation import imitation, imitation_table, write_steps
    from guided_rl.experiments.loading import check_episodes, load

    check_episodes(args.episodes)
    if args.csv and Path(args.csv).is_dir():
        raise ValueError(f"--csv {args.csv} is a folder; give a file name")
    if args.csv and not Path(args.csv).resolve().parent.is_dir():
        raise ValueError(f"--csv {args.csv}: its folder does not exist")
    run = load(args.run)
    # a wrong run or a missing teacher fails inside, before an episode is played
    result = imitation(run, episodes=args.episodes, seed=args.seed)
    print(
        f"grl imitation: {run.path} at step {run.step} ({run.source}) against its teacher "
        f"{run.model.teacher}, {args.episodes} episodes from seed {result.first_seed}, "
        f"the student's {run.metric} {statistics.fmean(result.returns[run.metric]):.2f}"
    )
    print("\n".join(imitation_table(result)))
    if args.csv:
        write_steps(result, args.csv)
        print(f"  {len(result.hidden)} steps written to {args.csv}")
    return 0


def _add_record(sub) -> None:
    p = sub.add_parser(
        "record",
        help="render episodes of a trained run as a GIF or MP4",
        description="Play episodes of a run's trained policy and write them as a GIF or MP4; "
        "the frames show what the agent does not see (RockSample's rock qualities, "
        "LunarLander's blind band).",
    )
    _add_playback_options(p, episodes=1, episodes_help="episodes (default 1)")
    p.add_argument("--out", required=True, help="file to write: .gif or .mp4")
    p.add_argument("--stochastic", action="store_true", help="sample actions (default: mode)")
    p.add_argument("--max-steps", type=int, default=1000, dest="max_steps")
    p.add_argument("--fps", type=float, help="frames per second (default: the task's)")


def _record(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.loading import load
    from guided_rl.experiments.record import check_output, record

    check_output(Path(args.out))
    run = load(args.run)
    written = record(
        run,
        args.out,
        fps=args.fps,
        episodes=args.episodes,
        view=args.view,
        deterministic=not args.stochastic,
        seed=args.seed,
        max_steps=args.max_steps,
    )
    returns = ", ".join(f"{r:.1f}" for r in written["returns"])
    print(f"grl record: {written['file']}: {written['frames']} frames, returns {returns}")
    return 0


def _tasks(args: argparse.Namespace, argv: list[str]) -> int:
    import guided_rl
    from guided_rl.envs.registry import TASKS

    del guided_rl  # imported for the registration of the tasks with Gymnasium
    width = max(len(t) for t in TASKS)
    name_width = max(len(t.report_name) for t in TASKS.values())
    for task in TASKS.values():
        d = task.defaults
        print(
            f"{task.id:<{width}}  {task.report_name:<{name_width}}  batch {d.on_policy_batch:<5} "
            f"{d.history_length} frame(s)  reports {d.metric}"
        )
    return 0


def _methods(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.methods import METHODS

    width = max(len(m) for m in METHODS)
    for method in METHODS.values():
        print(f"{method.name:<{width}}  {method.summary}")
    print("\n(--regime METHOD; what each trains, reads and tests on: docs/methods.md)")
    return 0


def _status(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.status import status_report

    print("\n".join(status_report(args.runs)))
    return 0


def _demo(args: argparse.Namespace, argv: list[str]) -> int:
    from guided_rl.experiments.demo import run_demo

    run_demo(steps=args.steps, seed=args.seed, out=Path(args.out), algo=args.algo)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="grl", description="Guided reinforcement learning under partial observability."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_train(sub)
    _add_sweep(sub)
    _add_report(sub)
    _add_eval(sub)
    _add_imitation(sub)
    _add_record(sub)
    summ = sub.add_parser(
        "summary",
        help="merge the cells of earlier reports' runs.csv into a summary.csv",
        description="Cells of reports whose run folders are not on this machine, from their "
        "runs.csv (finished runs only), merged into a summary.csv under a variant name. Several "
        "runs.csv make one cell of all their seeds (e.g. seeds 0-3 of one session's report and "
        "seed 4 of a later one); a seed given twice is refused.",
    )
    summ.add_argument("runs_csv", nargs="+", help="runs.csv files written by grl report")
    summ.add_argument(
        "--variant",
        action="append",
        required=True,
        help="the cells' variant: NAME for all, or ALGORITHM=NAME (repeatable), e.g. TRPO=sb3",
    )
    summ.add_argument("--out", required=True, help="the summary.csv to merge into")
    comp = sub.add_parser(
        "compare",
        help="test every cell of a summary.csv against the thesis's (Welch's t-test)",
        description="Every cell of a summary.csv that the thesis also has: the gap in the "
        "thesis's seed standard deviations and Welch's t-test of the two means, as a Markdown "
        "table (docs/report.md, 'Statistics').",
    )
    comp.add_argument("summary", help="a summary.csv written by grl report or grl summary")
    comp.add_argument(
        "--variant", action="append", help="only cells of this variant (repeatable), e.g. preset"
    )
    comp.add_argument("--csv", help="also write the table as CSV to this file")
    stat = sub.add_parser(
        "status",
        help="where each run folder stands: finished, running, stopped, steps, rate, ETA",
        description="One line per run folder under RUNS: its state (finished, running with "
        "the process that holds it, stopped at a checkpoint, not started), steps against its "
        "budget (a distill student's own teacher counted), its last-40 score so far, the "
        "rate of its current or last process and, while it trains, when it should finish. "
        "Reads the folders only, beside a running sweep.",
    )
    stat.add_argument("runs", nargs="+", help="run folders or folders containing runs")
    sub.add_parser("tasks", help="list the registered guided_rl tasks and their defaults")
    sub.add_parser("methods", help="list the methods (--regime values)")
    sub.add_parser("presets", help="list the thesis experiments grl sweep can run")
    demo = sub.add_parser(
        "demo", help="guided against partial TRPO on RockSample(4,4), a few minutes"
    )
    demo.add_argument("--steps", type=int, default=80_000, help="budget per run")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--algo", default="trpo", help="trpo (default), copos or ppo")
    demo.add_argument("--out", default="runs/demo", help="folder for the two runs")
    return parser


COMMANDS = {
    "train": _train,
    "sweep": _sweep,
    "report": _report,
    "eval": _eval,
    "imitation": _imitation,
    "record": _record,
    "summary": _summary,
    "compare": _compare,
    "status": _status,
    "tasks": _tasks,
    "methods": _methods,
    "presets": _presets,
    "demo": _demo,
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from guided_rl.experiments.sweep import SweepStopped

    try:
        return COMMANDS[args.command](args, argv)
    except SweepStopped as stop:
        print(f"grl {args.command}: {stop}", file=sys.stderr)
        return 128 + stop.signum
    except KeyboardInterrupt:
        hint = "; rerun the same command to resume" if args.command == "train" else ""
        print(f"grl {args.command}: interrupted{hint}", file=sys.stderr)
        return 130
    except ValueError as err:
        print(f"grl {args.command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away (`grl sweep --dry-run | head`): stop quietly, as Unix tools do.
        # Point stdout at devnull so that the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as err:
        # The machine's, not the user's or ours: a full disk, a read-only or vanished folder.
        where = f" ({err.filename})" if err.filename else ""
        hint = "; rerun the same command to resume" if args.command in ("train", "sweep") else ""
        print(f"grl {args.command}: error: {err.strerror or err}{where}{hint}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
