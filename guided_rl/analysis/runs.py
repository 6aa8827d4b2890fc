"""Find run folders and load them into tidy pandas frames.

The files of a run folder are described in ``docs/guidance.md``, "What is logged", and the
README (the run folder table).

The run folder is the record: everything here is read from a run's own files
(``config.json``, ``episodes.csv``, ``progress.csv``, ``summary.json``), never from the code
that produced it, so a report can be rebuilt from copied folders alone.

A *run folder* is a directory holding ``config.json`` together with at least one of
``episodes.csv``, ``progress.csv`` or ``summary.json``. A folder with ``config.json`` only (a
run that has not started training yet) is not a run; a sweep's own ``config.json`` one level
up is therefore not mistaken for a run either. Runs without ``summary.json`` are *unfinished*:
they are loaded as far as they got and flagged.
"""

from __future__ import annotations

import csv
import importlib.resources
import json
import os
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from guided_rl.envs.registry import MUJOCO_TASKS, TASKS
from guided_rl.experiments.loading import EVAL_CSV, POLICIES
from guided_rl.experiments.lock import LOCK_NAME
from guided_rl.methods import REGIMES, get_method

__all__ = [
    "LAST_N",
    "MUJOCO_TASKS",
    "RunSet",
    "find_runs",
    "last_n_series",
    "load_runs",
    "load_thesis_results",
    "task_metric",
    "thesis_labels",
    "thesis_task",
]

LAST_N = 40
"""Episodes in the thesis's table metric and learning curve (the last 40 training episodes)."""


_LOG_FILES = ("episodes.csv", "progress.csv", "summary.json")
_EPISODE_COLUMNS = ("step", "return", "discounted_return")
_PROGRESS_COLUMNS = ("step", "entropy")
_EVAL_COLUMNS = ("step", "policy", "mean_return", "mean_discounted_return")
_PLAYED_COLUMNS = ("step", "source", "view", "policy", "episodes", "mean")
_CONFIG_KEYS = ("task", "algo", "regime", "seed")
_ROCKSAMPLE = re.compile(r"^RockSample-(\d+)-(\d+)$")


# --------------------------------------------------------------------------- thesis naming
def thesis_task(task_id: str) -> str:
    """The thesis's name of a Gymnasium task id.

    ``guided_rl/RockSample-4-4-v0`` -> ``RockSample(4,4)``, ``guided_rl/Hopper-POMDP-v0`` ->
    ``Hopper``, ``guided_rl/LunarLander-POMDP-v0`` -> ``LunarLander-POMDP``. Ids of other
    namespaces lose only a ``-v0`` suffix (``acme/Foo-v0`` -> ``acme/Foo``). The library's
    tasks take their ``report_name`` from the registry (:mod:`guided_rl.envs.registry`).
    """
    if task_id in TASKS:
        return TASKS[task_id].report_name
    name = task_id.removeprefix("guided_rl/").removesuffix("-v0")
    base = name.removesuffix("-POMDP")
    if base in MUJOCO_TASKS:
        return base
    match = _ROCKSAMPLE.match(name)
    if match:
        return f"RockSample({match.group(1)},{match.group(2)})"
    return name


def thesis_labels(task_id: str, algo: str, regime: str) -> tuple[str, str, str]:
    """``(task, algorithm, observability)`` in the thesis's naming.

    ``full`` -> observability ``full``, algorithm as reports name it (upper-case but
    ``RecurrentPPO``); ``partial`` -> ``partial``;
    ``guided`` -> ``partial`` with algorithm ``<ALGO>-guided``; the other methods likewise
    (``PPO-asymmetric``, guided_rl/methods.py). Noisy-LunarLander's partial and guided runs are
    observability ``noisy``, as in the thesis's section 4.3.4.
    """
    from guided_rl.experiments.algorithms import algorithm_label  # imports torch: lazily

    method = get_method(regime)
    task = thesis_task(task_id)
    algorithm = algorithm_label(algo) + method.label
    observability = method.test_view
    if task == "Noisy-LunarLander" and observability == "partial":
        observability = "noisy"
    return task, algorithm, observability


_THESIS_COLUMNS = (
    "table",
    "task",
    "observability",
    "algorithm",
    "mean",
    "se",
    "seeds",
    "steps",
    "metric",
)


@lru_cache(maxsize=1)
def _thesis_results() -> pd.DataFrame:
    resource = importlib.resources.files("guided_rl") / "data" / "thesis_results.csv"
    with resource.open("r", newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], [r for r in rows[1:] if r]
    if tuple(header) != _THESIS_COLUMNS:
        raise ValueError(f"unexpected header in {resource}: {','.join(header)}")
    tail = len(_THESIS_COLUMNS) - 2
    records = []
    for row in body:
        # The file writes task names such as RockSample(4,4) unquoted; the task is the only
        # field that can hold commas, so it is everything between the first and last seven.
        records.append([row[0], ",".join(row[1:-tail]), *row[-tail:]])
    frame = pd.DataFrame(records, columns=list(_THESIS_COLUMNS))
    for column in ("mean", "se"):
        frame[column] = frame[column].astype(float)
    for column in ("seeds", "steps"):
        frame[column] = frame[column].astype(int)
    return frame


def load_thesis_results() -> pd.DataFrame:
    """Every number the thesis published (``guided_rl/data/thesis_results.csv``), as a copy.

    Columns: ``table, task, observability, algorithm, mean, se, seeds, steps, metric``.
    """
    return _thesis_results().copy()


def task_metric(task: str) -> str:
    """Column of ``episodes.csv`` the thesis reports for ``task`` (thesis naming).

    Taken from the thesis table when the task is there; else ``discounted_return`` for any
    RockSample and ``return`` otherwise.
    """
    thesis = _thesis_results()
    metrics = thesis.loc[thesis["task"] == task, "metric"].unique()
    if len(metrics):
        return str(metrics[0])
    return "discounted_return" if task.startswith("RockSample") else "return"


# --------------------------------------------------------------------------- discovery
def _is_run(folder: Path) -> bool:
    return (folder / "config.json").is_file() and any((folder / f).is_file() for f in _LOG_FILES)


def find_runs(paths: list[str | Path] | str | Path) -> list[Path]:
    """Run folders under ``paths``, sorted and without duplicates.

    Each path may be one run folder or any tree of them (searched recursively; a run's own
    subfolders, e.g. checkpoints or a student's own teacher, are not searched, also before the
    run has logged anything). Raises ``ValueError`` when a path does not
    exist or when no run folder is found at all.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    found: set[Path] = set()
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise ValueError(f"run path does not exist: {path}")
        if path.is_file():
            # Accept a run's file (e.g. .../config.json) as a pointer to its folder.
            path = path.parent
        if _is_run(path):
            found.add(path.resolve())
            continue
        for root, dirs, _files in os.walk(path):
            folder = Path(root)
            if _is_run(folder):
                found.add(folder.resolve())
                dirs[:] = []  # a run's subfolders hold checkpoints, not runs
            elif (folder / LOCK_NAME).is_file():
                # claimed by a run that has logged nothing yet: its subfolders are its own (a
                # distill run's teacher, training first, is part of the student, not a run)
                dirs[:] = []
            else:
                dirs.sort()
    if not found:
        shown = ", ".join(str(p) for p in paths) or "(no paths given)"
        raise ValueError(
            f"no run folder (config.json with episodes.csv, progress.csv or summary.json) "
            f"found under: {shown}"
        )
    return sorted(found)


# --------------------------------------------------------------------------- loading
def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read {path}: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(  # noqa: TRY004  (a corrupt file, the documented ValueError)
            f"cannot read {path}: expected a JSON object, got {type(data).__name__}"
        )
    return data


def _read_csv(path: Path, required: tuple[str, ...], text: tuple[str, ...] = ()) -> pd.DataFrame:
    """Read a run's CSV; every column except those in ``text`` must be numeric."""
    try:
        frame = pd.read_csv(path)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise ValueError(f"cannot read {path}: {err}") from err
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise ValueError(f"cannot read {path}: missing column(s) {', '.join(missing)}")
    for column in frame.columns:
        if column in text:
            continue
        converted = pd.to_numeric(frame[column], errors="coerce")
        # A value that is there but is not a number is corruption, not a missing entry.
        bad = converted.isna() & frame[column].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0]) + 2  # +1 header, +1 one-based
            raise ValueError(f"cannot read {path}: non-numeric {column!r} on line {row}")
        frame[column] = converted.astype(float)
    if frame["step"].isna().any():
        raise ValueError(f"cannot read {path}: empty 'step' entries")
    return frame


def _load_config(path: Path) -> dict:
    config = _read_json(path)
    missing = [k for k in _CONFIG_KEYS if k not in config]
    if missing:
        raise ValueError(f"cannot read {path}: missing key(s) {', '.join(missing)}")
    if not isinstance(config["task"], str) or not isinstance(config["algo"], str):
        # A wrong type in the file is a corrupt record: the documented ValueError.
        raise ValueError(f"cannot read {path}: 'task' and 'algo' must be strings")  # noqa: TRY004
    if config["regime"] not in REGIMES:
        raise ValueError(
            f"cannot read {path}: regime {config['regime']!r} is not one of {', '.join(REGIMES)}"
        )
    try:
        config["seed"] = int(config["seed"])
        config["steps"] = int(config["steps"]) if config.get("steps") is not None else None
    except (TypeError, ValueError) as err:
        raise ValueError(f"cannot read {path}: 'seed' and 'steps' must be integers") from err
    return config


def last_n_series(values: np.ndarray, n: int = LAST_N) -> np.ndarray:
    """At each episode, the mean of the last ``n`` episodes so far (fewer at the start).

    This is the learning curve's y value, the same quantity ``progress.csv`` logs as
    ``last40_return``.
    """
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return values
    cumsum = np.concatenate([[0.0], np.cumsum(values)])
    index = np.arange(1, values.size + 1)
    start = np.maximum(index - n, 0)
    return (cumsum[index] - cumsum[start]) / (index - start)


@dataclass
class RunSet:
    """Loaded runs as tidy frames, one row per run / episode / progress row.

    Attributes:
        runs: one row per run: ``run`` (index into the other frames), ``path``, ``task_id``,
            ``algo``, ``regime``, ``seed``, ``budget`` (config ``steps``, plus a student's teacher's
            steps), thesis naming
            ``task``, ``algorithm``, ``observability``, the reported ``metric``, ``finished``
            (``summary.json`` present), ``steps`` reached (last episode's step, or the summary's,
            plus a student's teacher's steps),
            ``episodes`` and ``last40`` (the run's mean ``metric`` over its last 40 episodes,
            NaN without episodes).
        episodes: ``episodes.csv`` of every run plus ``run`` and ``curve`` (mean ``metric`` of
            the last 40 episodes at that episode, the learning curve).
        progress: ``progress.csv`` of every run plus ``run`` (empty when no run has one).
    """

    runs: pd.DataFrame
    episodes: pd.DataFrame
    progress: pd.DataFrame
    excluded: tuple[tuple[str, str], ...] = ()
    """``(path, reason)`` of the run folders left out because they could not be trusted."""


def _load_run(folder: Path, index: int) -> tuple[dict, pd.DataFrame, pd.DataFrame]:
    config = _load_config(folder / "config.json")
    finished = (folder / "summary.json").is_file()
    summary = _read_json(folder / "summary.json") if finished else {}
    task, algorithm, observability = thesis_labels(config["task"], config["algo"], config["regime"])
    metric = task_metric(task)

    episodes_path = folder / "episodes.csv"
    if episodes_path.is_file():
        episodes = _read_csv(episodes_path, _EPISODE_COLUMNS)
    elif finished:
        raise ValueError(f"cannot read {episodes_path}: a finished run must have it")
    else:  # training has not logged anything yet
        episodes = pd.DataFrame({c: pd.Series(dtype=float) for c in _EPISODE_COLUMNS})
    progress_path = folder / "progress.csv"
    progress = (
        _read_csv(progress_path, _PROGRESS_COLUMNS)
        if progress_path.is_file()
        else pd.DataFrame({c: pd.Series(dtype=float) for c in _PROGRESS_COLUMNS})
    )

    final_eval = _final_evaluation(folder / "eval.csv", metric)
    played = _played_evaluation(folder / EVAL_CSV if finished else None)

    values = episodes[metric].to_numpy(dtype=float)
    if finished:
        _check_summary(folder, summary, metric, values)
    episodes["curve"] = last_n_series(values)
    episodes.insert(0, "run", index)
    progress.insert(0, "run", index)
    last_step = float(episodes["step"].iloc[-1]) if len(episodes) else 0.0
    if len(progress):
        last_step = max(last_step, float(progress["step"].iloc[-1]))
    steps = summary.get("steps", last_step) if finished else last_step
    # A student's budget holds its teacher's steps (docs/methods.md): the teacher it was given
    # (recorded at its start) or the one it trains first (planned in the config).
    taught = (config.get("_meta") or {}).get("teacher_steps") or config.get("teacher_steps") or 0
    row = {
        "run": index,
        "path": str(folder),
        "earlier": False,  # True for a run known only from an earlier report's runs.csv
        "curves": True,  # whether the figures have its curves (an earlier run's: curves.csv)
        "task_id": config["task"],
        "algo": config["algo"],
        "regime": config["regime"],
        "seed": config["seed"],
        "budget": (config["steps"] or 0) + taught,
        "teacher_steps": float(taught),
        "task": task,
        "algorithm": algorithm,
        "observability": observability,
        "metric": metric,
        "finished": finished,
        "steps": (float(steps) if steps is not None else last_step) + taught,
        "episodes": len(episodes),
        "last40": float(np.mean(values[-LAST_N:])) if len(values) else float("nan"),
        # the share of those episodes' steps that used the full state (full-view samples, a
        # teacher's actions): 0 when the cell is the partial-view policy's own score
        "last40_full_share": (
            float(np.nanmean(episodes["full_share"].to_numpy(float)[-LAST_N:]))
            if len(values) and "full_share" in episodes and episodes["full_share"].notna().any()
            else float("nan")
        ),
        "setting": run_setting(config),
        # the task's options (a RockSample layout moves its reference values), as sorted JSON
        "env_kwargs": json.dumps(config.get("env_kwargs") or {}, sort_keys=True),
        # Of the last session only when the run was resumed (from ``resumed_from_step``).
        "wall_minutes": float(summary.get("wall_time_s") or np.nan) / 60.0,
        # Which code and software stack made the run, so that seeds combined from several
        # reports (grl summary) say where each came from (the same seed on another MuJoCo or
        # NumPy build is another run: docs/results.md, "another software stack").
        **_provenance(config, summary),
        "resumed_from_step": float(summary.get("resumed_from_step") or np.nan),
        **final_eval,
        **played,
    }
    return row, episodes, progress


# The libraries whose builds change what a run computes (config.json's ``_meta.system``).
STACK_LIBRARIES = ("mujoco", "box2d", "numpy", "scipy", "torch", "gymnasium", "stable_baselines3")


def _code(system: dict) -> str:
    """A process's code as 7 characters of its commit, ``+dirty`` where tracked files of the
    package differed from that commit; empty where not recorded."""
    commit = (system.get("git_commit") or "")[:7]
    return f"{commit}+dirty" if commit and system.get("git_dirty") else commit


def _provenance(config: dict, summary: dict) -> dict[str, str]:
    """``code``: the git commit (7 characters) of the code that started the run, ``+dirty``
    where that code had uncommitted changes, and ``>`` the finishing code where a resume
    finished it with other code (``3e20d37>3bbb32d``); ``stack``: the versions of
    :data:`STACK_LIBRARIES` it ran on. Empty where config.json does not say."""
    system = (config.get("_meta") or {}).get("system") or {}
    started, finished = _code(system), _code(summary.get("code") or {})
    code = started if not finished or finished == started else f"{started}>{finished}"
    stack = " ".join(f"{name}={system[name]}" for name in STACK_LIBRARIES if system.get(name))
    return {"code": code, "stack": stack}


def _check_summary(folder: Path, summary: dict, metric: str, values: np.ndarray) -> None:
    """A finished run's ``episodes.csv`` must agree with its ``summary.json`` (a truncated or
    edited log would otherwise be reported as the run's result)."""
    key = "last40_discounted_return" if metric == "discounted_return" else "last40_return"
    n_logged, n_summary = len(values), summary.get("episodes")
    mine = float(np.mean(values[-LAST_N:])) if len(values) else float("nan")
    theirs = summary.get(key)
    if n_summary is not None and n_logged != n_summary:
        raise ValueError(
            f"{folder}: episodes.csv has {n_logged} episodes, summary.json {n_summary}"
        )
    if theirs is not None and not np.isclose(mine, float(theirs), rtol=1e-6, atol=1e-9):
        raise ValueError(
            f"{folder}: the last-40 of episodes.csv ({mine:.6g}) is not summary.json's ({theirs:.6g})"
        )


def _final_evaluation(path: Path, metric: str) -> dict[str, float]:
    """The last periodic evaluation in ``eval.csv`` (NaN where the run has none yet)."""
    result = {"eval_step": np.nan, "eval_deterministic": np.nan, "eval_stochastic": np.nan}
    if not path.is_file():
        return result
    frame = _read_csv(path, _EVAL_COLUMNS, text=("policy",))
    if frame.empty:
        return result
    last = frame[frame["step"] == frame["step"].max()]
    result["eval_step"] = float(last["step"].iloc[0])
    for policy in POLICIES:
        rows = last[last["policy"] == policy]
        if len(rows):
            result[f"eval_{policy}"] = float(rows[f"mean_{metric}"].iloc[-1])
    return result


def _played_evaluation(path: Path | None) -> dict[str, float]:
    """The latest ``grl eval`` of a finished run's final model (``model.zip``) on its test
    view, from ``grl_eval.csv``: the mean of the task's metric for each policy and the
    episodes played (the fewer of the two). NaN where there is none: evaluations of a
    checkpoint or on another view are diagnoses, not the run's result."""
    result = {"played_episodes": np.nan} | {f"played_{policy}": np.nan for policy in POLICIES}
    if path is None or not path.is_file():
        return result
    frame = _read_csv(path, _PLAYED_COLUMNS, text=("source", "view", "policy", "metric"))
    final = frame[(frame["source"] == "model.zip") & (frame["view"] == "test")]
    episodes = []
    for policy in POLICIES:
        rows = final[final["policy"] == policy]
        if len(rows):
            result[f"played_{policy}"] = float(rows["mean"].iloc[-1])
            episodes.append(float(rows["episodes"].iloc[-1]))
    if episodes:
        result["played_episodes"] = min(episodes)
    return result


# Config fields that decide what a run learns, beyond the task, algorithm and regime that the
# thesis's naming holds and the seed: the runs of one table cell must agree on every one.
SETTING_FIELDS = (
    "task", "steps", "n_envs", "history_length", "include_flag", "include_prev_action",
    "clear_history_on_reset", "schedule", "schedule_end", "replay_mixing", "truncation",
    "algo_kwargs", "env_kwargs", "hide", "noise", "state", "teacher_steps",
)  # fmt: skip


def run_setting(config: dict) -> str:
    """The run's setting (:data:`SETTING_FIELDS`) as sorted JSON: what distinguishes runs of
    one algorithm beyond the thesis's naming (COPOS's mode, TRPO's baseline style, any other
    ``--set``, the task's options, the budget, ...)."""
    # A field the run's config lacks was added later, with the behaviour before it as default.
    setting = {name: config.get(name, _setting_default(name)) for name in SETTING_FIELDS}
    kwargs = dict(setting["algo_kwargs"] or {})
    if config.get("algo") == "copos":
        kwargs.setdefault("mode", "faithful")  # runs recorded before the mode was explicit
    setting["algo_kwargs"] = kwargs
    setting["env_kwargs"] = dict(setting["env_kwargs"] or {})
    return json.dumps(setting, sort_keys=True, default=str)


def _setting_default(name: str):
    from guided_rl.experiments.config import TrainConfig

    spec = TrainConfig.__dataclass_fields__[name]
    return spec.default_factory() if callable(spec.default_factory) else spec.default


def _setting_differences(encoded: list[str]) -> str:
    """``"steps (1000, 5000); algo_kwargs.mode ('faithful', 'safe')"``: the fields in which the
    settings ``encoded`` (:func:`run_setting`) differ."""
    settings = [json.loads(v) for v in encoded]
    flat = [
        {
            **{k: v for k, v in s.items() if k not in ("algo_kwargs", "env_kwargs")},
            **{
                f"{group}.{k}": v
                for group in ("algo_kwargs", "env_kwargs")
                for k, v in s[group].items()
            },
        }
        for s in settings
    ]
    names = sorted(set().union(*flat))
    parts = []
    for name in names:
        values = {json.dumps(f.get(name), sort_keys=True) for f in flat}
        if len(values) > 1:
            parts.append(f"{name} ({', '.join(sorted(values))})")
    return "; ".join(parts)


def _check_one_setting_per_cell(frame: pd.DataFrame) -> None:
    """One table cell must not average different settings (faithful and safe COPOS, two
    budgets, two RockSample layouts, ...); an empty setting (a row of an older runs.csv that
    records none) is unknown, not different."""
    for key, group in frame.groupby(["task", "algorithm", "observability"]):
        settings = sorted(set(group["setting"]) - {""})
        if len(settings) > 1:
            raise ValueError(
                f"the runs of {' / '.join(key)} differ in {_setting_differences(settings)}: "
                "report them separately"
            )


def load_runs(paths: list[str | Path] | str | Path, skip_broken: bool = False) -> RunSet:
    """Find every run folder under ``paths`` (see :func:`find_runs`) and load it.

    Raises ``ValueError`` naming the file when a ``config.json``, ``episodes.csv``,
    ``progress.csv`` or ``summary.json`` cannot be read, when a finished run's ``episodes.csv``
    disagrees with its ``summary.json``, and when no run is found. With ``skip_broken`` such
    runs are left out and listed in :attr:`RunSet.excluded` instead (an error only when no run
    is left).
    """
    rows, episodes, progress, excluded = [], [], [], []
    for folder in find_runs(paths):
        try:
            row, ep, pr = _load_run(folder, len(rows))
        except ValueError as err:
            if not skip_broken:
                raise
            excluded.append((str(folder), str(err)))
            continue
        rows.append(row)
        episodes.append(ep)
        progress.append(pr)
    if not rows:
        raise ValueError("no run could be read: " + "; ".join(reason for _, reason in excluded))
    frame = pd.DataFrame(rows)
    _check_one_setting_per_cell(frame)
    return RunSet(
        runs=frame,
        episodes=pd.concat(episodes, ignore_index=True),
        progress=pd.concat(progress, ignore_index=True),
        excluded=tuple(excluded),
    )


# --------------------------------------------------------------------------- earlier reports
# What a runs.csv row must hold to join a report (runs.csv files written by grl report).
EARLIER_COLUMNS = ("task", "algorithm", "observability", "seed", "finished", "steps", "budget",
                   "episodes", "last40")  # fmt: skip


def _algo_and_regime(algorithm: str, observability: str) -> tuple[str, str]:
    """``("COPOS-guided", "partial")`` -> ``("copos", "guided")``: the thesis's naming back to
    grl's (the inverse of :func:`thesis_labels` on the algorithm and observability)."""
    from guided_rl.experiments.algorithms import ALGORITHMS, algorithm_label
    from guided_rl.methods import METHODS

    view = "partial" if observability == "noisy" else observability
    for algo in ALGORITHMS:
        for name, method in METHODS.items():
            if algorithm_label(algo) + method.label == algorithm and method.test_view == view:
                return algo, name
    raise ValueError(f"no algorithm and method of grl is called {algorithm} ({observability})")


def _number(value: object) -> float:
    """A runs.csv entry as a float (NaN where the file has no such column or value)."""
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return float("nan")


def _teacher_steps(row: dict, setting: dict) -> float:
    """A given teacher's steps (newer runs.csv files), else the planned own teacher's."""
    given = _number(row.get("teacher_steps"))
    return given if np.isfinite(given) else float(setting.get("teacher_steps") or 0)


def _task_id(task: str, setting: dict) -> str:
    if setting.get("task"):
        return str(setting["task"])
    ids = [task_id for task_id, entry in TASKS.items() if entry.report_name == task]
    if len(ids) != 1:
        raise ValueError(f"cannot tell which task {task!r} is (a runs.csv row without a setting)")
    return ids[0]


def refuse_a_seed_in_two_sources(rows: pd.DataFrame) -> None:
    """One seed of a cell counts once: refuse (naming both) a seed that two sources hold.

    ``rows`` has ``task, algorithm, observability, seed`` and ``source``, which file (or which
    report's set of run folders) a row comes from; an optional ``where`` is what the error names
    for a row (the source by default). A seed repeated *within* one source is that source's
    business: a report warns of it in its run table."""
    if rows.empty:
        return
    rows = rows if "where" in rows else rows.assign(where=rows["source"])
    for (task, algorithm, observability, seed), group in rows.groupby(
        ["task", "algorithm", "observability", "seed"], sort=True
    ):
        if group["source"].nunique() > 1:
            first, second = group.drop_duplicates("source")["where"].astype(str).tolist()[:2]
            raise ValueError(
                f"{task} {algorithm} {observability}: seed {seed} is in {first} and in {second}"
            )


def _read_report_csv(
    path: str | Path, required: tuple[str, ...], dtype: dict[str, type], kind: str
) -> pd.DataFrame:
    """A file a report wrote; a one-line error for one that cannot be read or lacks a
    ``required`` column (``kind`` names what it should be)."""
    path = Path(path)
    try:
        frame = pd.read_csv(path, dtype=dtype)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise ValueError(f"cannot read {path}: {err}") from None
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise ValueError(f"{path} is not a report's {kind} (lacks {', '.join(missing)})")
    return frame


def read_runs_csv(path: str | Path, required: tuple[str, ...] = EARLIER_COLUMNS) -> pd.DataFrame:
    """A report's ``runs.csv`` (``finished`` as booleans); a one-line error for a file that
    cannot be read or lacks a ``required`` column."""
    frame = _read_report_csv(
        path, required, {"setting": str, "code": str, "stack": str, "path": str}, "runs.csv"
    )
    frame["finished"] = frame["finished"].astype(str).str.lower() == "true"
    return frame


# An earlier run's path is the trail of runs.csv files it came through, newest first, then its
# folder as the first report named it: "b/runs.csv: a/runs.csv: copos-partial/seed0".
EARLIER_SEPARATOR = ": "


def earliest_source(path: str) -> str:
    """An earlier run's path shortened to the report that first listed its run folder (the one
    with its curves) and that folder; a run folder's path is returned as it is."""
    *files, folder = path.split(EARLIER_SEPARATOR)
    if not files or not all(f.endswith(".csv") for f in files):
        return path
    return f"{files[-1]}{EARLIER_SEPARATOR}{folder}"


def _finished_folders(runs: pd.DataFrame) -> dict[tuple, list[tuple[dict, int, float]]]:
    """This report's finished run folders by cell and seed: each one's setting, episodes and
    last-40 score, what :func:`_is_a_folder_here` compares an earlier row with."""
    index: dict[tuple, list[tuple[dict, int, float]]] = {}
    for folder in runs[runs["finished"].astype(bool)].to_dict("records") if len(runs) else []:
        key = (folder["task"], folder["algorithm"], folder["observability"], int(folder["seed"]))
        setting = json.loads(str(folder["setting"]) or "{}")
        index.setdefault(key, []).append(
            (setting, int(folder["episodes"]), float(folder["last40"]))
        )
    return index


def _is_a_folder_here(row: dict, folders: dict[tuple, list[tuple[dict, int, float]]]) -> bool:
    """Whether an earlier report's ``row`` is one of this report's finished run ``folders``
    (:func:`_finished_folders`): the same cell, seed and setting (newer files record it) and
    the same episodes and last-40 score. Such a row counts once, as the folder (which has its
    curves); a row that differs in any of them is another run of that seed, which the caller
    refuses."""
    setting = row.get("setting")
    if not isinstance(setting, str) or not setting:
        return False
    key = (row["task"], row["algorithm"], row["observability"], int(row["seed"]))
    wanted = json.loads(setting)
    return any(
        folder_setting == wanted
        and episodes == int(row["episodes"])
        and np.isclose(last40, float(row["last40"]), rtol=1e-12, atol=0.0)
        for folder_setting, episodes, last40 in folders.get(key, [])
    )


CURVES_FILE = "curves.csv"
"""The curves of a report's runs, beside its runs.csv (:func:`guided_rl.analysis.plots.curves_frame`)."""

CURVES = {"learning": ("episodes", "curve"), "entropy": ("progress", "entropy")}
"""curves.csv's curve names -> the run set's frame and column that hold each."""


def read_curves(table: str | Path) -> dict[str, dict[str, tuple[float, np.ndarray]]]:
    """The curves that travel with the runs.csv ``table``: run path -> curve name ->
    ``(grid_end, values)``; empty when the report wrote none (reports before curves.csv)."""
    path = Path(table).with_name(CURVES_FILE)
    if not path.is_file():
        return {}
    frame = _read_report_csv(
        path, ("path", "curve", "grid_end", "v0"), {"path": str, "curve": str}, CURVES_FILE
    )
    values = frame.filter(regex=r"^v\d+$").to_numpy(float)
    curves: dict[str, dict[str, tuple[float, np.ndarray]]] = {}
    for row, run_values in zip(frame.to_dict("records"), values, strict=True):
        curves.setdefault(str(row["path"]), {})[str(row["curve"])] = (
            float(row["grid_end"]),
            run_values,
        )
    return curves


def _curve_rows(
    run: int, curves: dict[str, tuple[float, np.ndarray]], taught: float
) -> dict[str, pd.DataFrame]:
    """An earlier run's stored curves as rows of a run set's frames (frame name -> rows).
    Their steps are a student's own, as in its folder's files: the figures add its teacher's
    steps back (:func:`guided_rl.analysis.plots.task_curves`)."""
    frames = {}
    for curve, (frame, column) in CURVES.items():
        grid_end, values = curves.get(curve, (0.0, np.array([])))
        steps = np.linspace(0.0, grid_end, len(values)) - taught
        keep = np.isfinite(values)
        frames[frame] = pd.DataFrame({"run": run, "step": steps[keep], column: values[keep]})
    return frames


def add_earlier_runs(runset: RunSet, tables: list[str | Path]) -> RunSet:
    """``runset`` plus the finished runs of earlier reports' ``runs.csv`` (``earlier`` True):
    run folders stay on the machine that trained them, a report's runs.csv travels. Those runs
    join the tables and statistics with their last-40 scores, and the figures with the curves
    their report stored beside its runs.csv (``curves.csv``, where it wrote one).

    A row's setting (the ``setting`` column of newer files) is checked like a folder's: one cell
    must not mix settings. A row of an older file, without one, takes its cell's setting from
    this report's run folders (the caller vouches for it by giving the file). A row that is
    one of this report's run folders (:func:`_is_a_folder_here`) counts once, as the folder,
    with its curves; any other seed that two sources hold in one cell is refused, naming both.
    """
    runs = runset.runs
    cell_settings = {
        key: group["setting"].iloc[0]
        for key, group in runs.groupby(["task", "algorithm", "observability"])
    }
    folders = _finished_folders(runs)
    rows, frames = [], {"episodes": [runset.episodes], "progress": [runset.progress]}
    held = [runs.assign(source="", where=runs["path"].astype(str))] if len(runs) else []
    for table in tables:
        frame = read_runs_csv(table)
        stored = read_curves(table)
        finished = frame[frame["finished"]]
        here = [_is_a_folder_here(row, folders) for row in finished.to_dict("records")]
        finished = finished.loc[~np.array(here, dtype=bool)]
        held.append(finished.assign(source=str(table), where=str(table)))
        for row in finished.to_dict("records"):
            cell = (row["task"], row["algorithm"], row["observability"])
            text = row.get("setting")
            text = text if isinstance(text, str) and text else cell_settings.get(cell, "")
            setting = json.loads(text) if text else {}
            algo, regime = _algo_and_regime(row["algorithm"], row["observability"])
            run, taught = len(runs) + len(rows), _teacher_steps(row, setting)
            curves = stored.get(str(row.get("path", "")), {})
            if curves:
                for name, part in _curve_rows(run, curves, taught).items():
                    frames[name].append(part)
            rows.append(
                {
                    **{
                        c: row.get(c, np.nan)
                        for c in (
                            "eval_step",
                            "eval_deterministic",
                            "eval_stochastic",
                            "played_episodes",
                            "played_deterministic",
                            "played_stochastic",
                            "wall_minutes",
                            "resumed_from_step",
                        )
                    },  # fmt: skip
                    "run": run,
                    "path": f"{table}{EARLIER_SEPARATOR}{row.get('path', '')}",
                    "earlier": True,
                    "curves": bool(curves),
                    "task_id": _task_id(row["task"], setting),
                    "algo": algo,
                    "regime": regime,
                    "seed": int(row["seed"]),
                    "budget": float(row["budget"]),
                    # a given teacher's steps (newer files), else the planned own teacher's
                    "teacher_steps": taught,
                    "task": row["task"],
                    "algorithm": row["algorithm"],
                    "observability": row["observability"],
                    "metric": task_metric(row["task"]),
                    "finished": True,
                    "steps": float(row["steps"]),
                    "episodes": int(row["episodes"]),
                    "last40": float(row["last40"]),
                    "last40_full_share": _number(row.get("last40_full_share")),
                    "setting": text,
                    "env_kwargs": json.dumps(setting.get("env_kwargs") or {}, sort_keys=True),
                    "code": row.get("code") if isinstance(row.get("code"), str) else "",
                    "stack": row.get("stack") if isinstance(row.get("stack"), str) else "",
                }
            )
    cell_and_seed = ["task", "algorithm", "observability", "seed", "source", "where"]
    refuse_a_seed_in_two_sources(pd.concat([h[cell_and_seed] for h in held], ignore_index=True))
    if not rows:
        return runset
    added = pd.DataFrame(rows)
    frame = added if runs.empty else pd.concat([runs, added], ignore_index=True)
    frame["finished"] = frame["finished"].astype(bool)
    frame["earlier"] = frame["earlier"].astype(bool)
    frame["curves"] = frame["curves"].astype(bool)
    _check_one_setting_per_cell(frame)
    return RunSet(
        runs=frame,
        episodes=pd.concat(frames["episodes"], ignore_index=True),
        progress=pd.concat(frames["progress"], ignore_index=True),
        excluded=runset.excluded,
    )
