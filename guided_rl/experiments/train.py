"""One run: one config, one seed, one process, one run folder."""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib.util
import io
import json
import os
import pickle
import platform
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import torch
from gymnasium import spaces
from stable_baselines3.common.logger import Logger, make_output_format
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnvWrapper

from guided_rl.algos.asymmetric import asymmetric_policy
from guided_rl.experiments.algorithms import (
    ALGORITHMS,
    algorithm_kwargs,
    baseline_style,
    split_for_own_teacher,
    student_kwargs,
)
from guided_rl.experiments.checkpoint import (
    CHECKPOINT_NAME,
    Checkpointer,
    ReplayableEnv,
    read_checkpoint,
    restore_env_state,
    restore_rng_state,
    restore_unsaved_model_state,
    truncate_csv,
)
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.evaluation import PeriodicEvaluation
from guided_rl.experiments.lock import RunLock
from guided_rl.experiments.logging import RunLogger, last40
from guided_rl.experiments.tasks import make_task, registered, task_defaults
from guided_rl.guidance.buffer import GuidedReplayBuffer
from guided_rl.guidance.callback import GuidanceCallback
from guided_rl.guidance.schedules import make_schedule
from guided_rl.methods import Method, get_method
from guided_rl.wrappers.critic import CriticObservation
from guided_rl.wrappers.finite import FiniteCheck
from guided_rl.wrappers.history import HistoryObservation
from guided_rl.wrappers.vector import SharedInfoVecEnv

PACKAGE_FOLDER = Path(__file__).resolve().parents[1]
"""The folder guided_rl is imported from (the checkout whose code a run executes)."""


class TruncationAsTermination(VecEnvWrapper):
    """Time-limit cuts count as terminal, as in OpenAI baselines: SB3 bootstraps the value of
    the last state only where ``info["TimeLimit.truncated"]`` is set, so it is cleared."""

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if info.get("TimeLimit.truncated"):
                info["TimeLimit.truncated"] = False
        return obs, rewards, dones, infos


def history_options(config: TrainConfig) -> dict[str, Any]:
    """History wrapper options: the config's, else the task's defaults."""
    defaults = task_defaults(config.task)
    pick = lambda value, default: default if value is None else value  # noqa: E731
    algorithm_frames = ALGORITHMS[config.algo].history_length  # a recurrent policy: 1 frame
    return dict(
        length=pick(config.history_length, pick(algorithm_frames, defaults.history_length)),
        include_flag=pick(config.include_flag, defaults.include_flag),
        include_prev_action=pick(config.include_prev_action, defaults.include_prev_action),
        clear_on_reset=config.clear_history_on_reset,
    )


def make_env(
    config: TrainConfig,
    mode: str,
    record_transitions: bool = False,
    render_mode: str | None = None,
    training: bool = False,
) -> gym.Env:
    """The task wrapped in its history of frames, emitting ``mode`` (``"partial"`` at test time);
    ``render_mode`` is passed to the task (``"rgb_array"`` for ``grl record``).

    For an asymmetric method the observation carries the critic's part too
    (:class:`~guided_rl.wrappers.critic.CriticObservation`), filled only when ``training``:
    evaluation and playback envs get zeros there."""
    options = dict(config.env_kwargs)
    if render_mode is not None:
        options["render_mode"] = render_mode
    # FiniteCheck inside ReplayableEnv: a resumed episode is replayed through it, so its step
    # count stays right.
    task = make_task(config.task, options, config.hide, config.noise, config.state)
    env = ReplayableEnv(FiniteCheck(task, config.task))
    env = HistoryObservation(
        env, mode=mode, record_transitions=record_transitions, **history_options(config)
    )
    extra = critic_extra(get_method(config.regime))
    if extra is not None:
        env = CriticObservation(env, extra, hidden=not training)
    return Monitor(env)


def critic_extra(method: Method) -> str | None:
    """What :class:`CriticObservation` appends for ``method`` (``None``: nothing)."""
    return {"actor": None, "full_history": "full_history", "history_and_state": "history_and_view"}[
        method.critic
    ]


def critic_slices(method: Method, obs_size: int, actor_size: int):
    """``(actor_input, critic_input)`` of an asymmetric policy on ``[history | extra]``: the
    critic reads the extra part alone (the full history, or the partial history and the full
    view), never the actor's part, whose samples a guided actor mixes."""
    return (0, actor_size), (actor_size, obs_size)


def make_test_env(config: TrainConfig) -> gym.Env:
    """The evaluation env: partial view, flag 0 (full view only for the ``full`` regime)."""
    return make_env(config, get_method(config.regime).test_view)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)


def _algorithm(config: TrainConfig, action_space: spaces.Space) -> tuple[type, dict[str, Any]]:
    """The algorithm class and its keywords for ``config`` on a task with ``action_space``."""
    if config.algo == "sac" and not isinstance(action_space, spaces.Box):
        raise ValueError(
            f"sac needs a continuous (Box) action space; {config.task} has {action_space}"
        )
    make = student_kwargs if get_method(config.regime).teacher else algorithm_kwargs
    overrides = copy.deepcopy(config.algo_kwargs)  # SB3 adds keys to nested policy_kwargs in place
    if config.teacher_steps:  # the teacher's own parameters are not the student's
        overrides = split_for_own_teacher(config.algo, overrides)[0]
    discrete = isinstance(action_space, spaces.Discrete)
    return make(config.algo, task_defaults(config.task), discrete, overrides)


def check_teacher(config: TrainConfig) -> None:
    """Raise ``ValueError`` unless ``config.teacher`` can teach ``config``'s student: a ``full``
    run of the same task with the same options (``--env-set``, hidden dims, noise, privileged
    state: a teacher of another RockSample layout would label this layout's states), the same
    algorithm and the same history of frames."""
    folder = Path(config.teacher)
    try:
        teacher = TrainConfig.load(folder / "config.json")
    except (OSError, ValueError) as err:
        raise ValueError(f"--teacher {folder}: not a run folder ({err})") from None
    wrong = [
        f"{name} {getattr(teacher, name)!r} (the student's: {mine!r})"
        for name, mine in (
            ("regime", "full"),
            ("task", config.task),
            ("env_kwargs", config.env_kwargs),
            ("hide", config.hide),
            ("noise", config.noise),
            ("state", config.state),
            ("algo", config.algo),
        )
        if getattr(teacher, name) != mine
    ]
    if history_options(teacher) != history_options(config):
        wrong.append(
            f"history {history_options(teacher)} (the student's: {history_options(config)})"
        )
    if wrong:
        raise ValueError(f"--teacher {folder} cannot teach this run: it has {'; '.join(wrong)}")


TEACHER_FOLDER = "teacher"
"""Where a ``distill`` run with ``teacher_steps`` trains its own teacher, inside its folder."""


def own_teacher(config: TrainConfig) -> TrainConfig:
    """The ``full`` run that a ``distill`` config with ``teacher_steps`` trains first: the
    same task, algorithm, history, seed and batch, with its algorithm's part of ``--set``
    (:func:`~guided_rl.experiments.algorithms.split_for_own_teacher`)."""
    kwargs = split_for_own_teacher(config.algo, config.algo_kwargs)[1]
    return dataclasses.replace(
        config, regime="full", teacher=None, teacher_steps=None, steps=config.teacher_steps,
        algo_kwargs=kwargs,
    )  # fmt: skip


def student_config(config: TrainConfig, out: Path) -> TrainConfig:
    """``config`` as the student is built from it: a run's own teacher is ``out/teacher``, and
    the student keeps the part of ``--set`` that is not its teacher's alone (COPOS's ``mode``
    trained the teacher; DAgger has none)."""
    if not config.teacher_steps:
        return config
    return dataclasses.replace(
        config, teacher=str(out / TEACHER_FOLDER), teacher_steps=None,
        algo_kwargs=split_for_own_teacher(config.algo, config.algo_kwargs)[0],
    )  # fmt: skip


def teacher_steps(config: TrainConfig) -> int | None:
    """Environment steps the run's teacher was trained for (``None``: no teacher)."""
    if config.teacher is None:
        return None
    from guided_rl.experiments.loading import load

    return int(load(config.teacher).step)


def _check_same_teacher(out: Path, taught: int | None) -> None:
    """A resumed student must be taught by the teacher it started with: a teacher folder that
    has trained on since (a newer checkpoint, a finished model) would label the rest of the
    run with another policy. Its step count, recorded at the first start, must not change."""
    if taught is None:
        return
    recorded = (json.loads((out / "config.json").read_text()).get("_meta") or {}).get(
        "teacher_steps"
    )
    if recorded is not None and int(recorded) != int(taught):
        raise ValueError(
            f"the teacher of {out} has changed since the run started ({recorded} steps then, "
            f"{taught} now): resume it with the teacher it started with, or train it afresh "
            "in a new folder"
        )


def check_runnable(config: TrainConfig) -> None:
    """Raise ``ValueError`` for what would stop ``config`` as soon as it starts: a task option
    or hyperparameter that does not exist, SAC on discrete actions, TensorBoard asked for but
    not installed. Builds the task once."""
    if config.tensorboard and importlib.util.find_spec("tensorboard") is None:
        raise ValueError(
            "--tensorboard needs the tensorboard package: pip install 'guided-rl[tensorboard]'"
        )
    env = make_task(config.task, config.env_kwargs, config.hide, config.noise, config.state)
    try:
        _algorithm(config, env.action_space)
        if config.teacher_steps:
            check_runnable(own_teacher(config))
        elif get_method(config.regime).teacher:
            from guided_rl.experiments.loading import load

            check_teacher(config)
            load(config.teacher)  # something trained to teach with (a model or a checkpoint)
        if get_method(config.regime).needs_full_view:
            _, info = env.reset(seed=config.seed)
            if "full_obs" not in info:
                raise ValueError(
                    f"the {config.regime} regime needs the full view, and {config.task} gives no "
                    'info["full_obs"]: describe its partial view with --hide DIMS or --noise '
                    "SIGMA, or train --regime partial"
                )
    finally:
        env.close()


def build(config: TrainConfig):
    """Build the vectorized env, the model and the callbacks of a run (no training)."""
    spec = ALGORITHMS[config.algo]
    method = get_method(config.regime)
    guided = method.guided
    record = guided and not spec.on_policy

    def factory():
        return make_env(config, method.train_view, record_transitions=record, training=True)

    venv = SharedInfoVecEnv([factory] * config.n_envs)
    if config.truncation == "terminal":
        venv = TruncationAsTermination(venv)
    venv.seed(config.seed)
    cls, kwargs = _algorithm(config, venv.action_space)
    policy = spec.policy
    if method.teacher:
        # DAgger's student reads the partial history; the teacher the full one behind it.
        actor_size = venv.get_attr("actor_size")[0]
        kwargs["teacher"] = str(config.teacher)
        kwargs["policy_kwargs"] = {
            **kwargs.get("policy_kwargs", {}),
            "actor_input": (0, actor_size),
            "critic_input": (0, actor_size),
        }
    elif method.asymmetric:
        policy = asymmetric_policy(cls)
        actor_size = venv.get_attr("actor_size")[0]
        actor, critic = critic_slices(method, venv.observation_space.shape[0], actor_size)
        kwargs["policy_kwargs"] = {
            **kwargs.get("policy_kwargs", {}),
            "actor_input": actor,
            "critic_input": critic,
        }
    if record:
        kwargs["replay_buffer_class"] = GuidedReplayBuffer
        kwargs["replay_buffer_kwargs"] = {
            **kwargs.get("replay_buffer_kwargs", {}),
            "mixing": config.replay_mixing,
        }
    with warnings.catch_warnings():
        # The thesis's batch 5000 is no multiple of its critic minibatch 64: that is intended.
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        model = cls(policy, venv, seed=config.seed, device="cpu", verbose=0, **kwargs)

    guidance = None
    if guided:
        if spec.on_policy:
            total = config.total_iterations(model.n_steps)
        else:
            total = config.steps
        schedule = make_schedule(config.schedule, end=max(config.schedule_end * total, 1e-9))
        guidance = GuidanceCallback(schedule)
        p_full = lambda: guidance.p_full  # noqa: E731
    else:
        constant = 1.0 if method.actor == "full" else 0.0
        p_full = lambda: constant  # noqa: E731
    return venv, model, guidance, p_full, kwargs


def run_sb3_logger(out: Path, step: int, tensorboard: bool) -> Logger:
    """SB3's logger of a run: its CSV under ``sb3/from-STEP/`` (one per start of the process),
    and with ``tensorboard`` the same scalars as events in ``tensorboard/`` (one folder for the
    whole run, so TensorBoard shows a resumed run as one curve)."""
    csv_dir = out / "sb3" / f"from-{step}"
    csv_dir.mkdir(parents=True, exist_ok=True)
    formats = [make_output_format("csv", str(csv_dir))]
    if tensorboard:
        events = make_output_format("tensorboard", str(out / "tensorboard"))
        if step > 0:
            # A resumed run: hide the events logged after its checkpoint before the kill.
            from torch.utils.tensorboard import SummaryWriter

            events.writer.close()
            events.writer = SummaryWriter(log_dir=str(out / "tensorboard"), purge_step=step)
        formats.append(events)
    return Logger(str(csv_dir), formats)


@functools.cache
def code_identity(folder: Path = PACKAGE_FOLDER) -> tuple[str | None, bool]:
    """``(commit, dirty)`` of the code in ``folder`` (guided_rl's own folder by default): the
    git ``HEAD`` of its repository and whether a tracked file under ``folder`` differs from it.
    ``(None, False)`` outside a git checkout. Computed once per process, at its first call,
    which :func:`train` makes before anything else: a commit made while a run trains is not the
    code that run imported."""

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", *args], capture_output=True, text=True, cwd=folder, timeout=5
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD") or None
    changed = git("status", "--porcelain", "--untracked-files=no", "--", ".") if commit else None
    return commit, bool(changed)


def system_info() -> dict[str, Any]:
    """The code and software stack of this process (config.json's ``_meta.system``):
    ``git_commit`` and ``git_dirty`` (:func:`code_identity`), ``code_path`` (the folder
    guided_rl was imported from: a checkout other than the one you meant shows here), then the
    versions of Python, torch, the RL libraries and the simulators."""
    import gymnasium
    import sb3_contrib
    import stable_baselines3

    import guided_rl

    commit, dirty = code_identity()
    return {
        "git_commit": commit,
        "git_dirty": dirty,
        "code_path": str(PACKAGE_FOLDER),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "guided_rl": guided_rl.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
        "numpy": np.__version__,
        # the simulators: a MuJoCo or Box2D release changes the physics, hence the numbers
        **{name: _version(name) for name in ("mujoco", "box2d", "scipy")},
    }


def _version(distribution: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(distribution)
    except PackageNotFoundError:
        return None


RUN_FILES = (
    "sb3",
    "tensorboard",
    "config.json",
    "episodes.csv",
    "progress.csv",
    "eval.csv",
    "model.zip",
    "summary.json",
    CHECKPOINT_NAME,
)


def run_state(out: str | Path) -> str:
    """``"new"``, ``"finished"`` (has summary.json), ``"resumable"`` (has a checkpoint) or
    ``"started"`` (began but was killed before its first checkpoint)."""
    out = Path(out)
    if (out / "summary.json").exists():
        return "finished"
    if (out / CHECKPOINT_NAME).exists():
        return "resumable"
    if (out / "config.json").exists():
        return "started"
    return "new"


def _check_same_config(config: TrainConfig, out: Path) -> None:
    saved = TrainConfig.load(out / "config.json")
    diff = config.differences(saved)
    if diff:
        details = ", ".join(
            f"{k}: folder has {getattr(saved, k)!r}, asked {getattr(config, k)!r}" for k in diff
        )
        raise ValueError(
            f"{out} holds a run with a different config ({details}); choose another --out"
        )


def _check_out(out: Path) -> None:
    """``out`` must be a folder we can write, or a path where one can be made."""
    for parent in (out, *out.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--out {out}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ValueError(f"--out {out}: cannot write in {parent}")
            return


def _check_checkpoint_identity(checkpoint: dict, config: TrainConfig, out: Path) -> None:
    """A checkpoint resumes only the run that wrote it (same config, seed included)."""
    saved = checkpoint.get("config")
    try:
        theirs = TrainConfig.from_dict(saved) if isinstance(saved, dict) else None
    except (TypeError, ValueError):
        theirs = None
    diff = None if theirs is None else config.differences(theirs)
    if theirs is None or diff:
        what = (
            "no config"
            if theirs is None
            else ", ".join(f"{k}={getattr(theirs, k)!r}" for k in diff)
        )
        raise ValueError(
            f"{out / CHECKPOINT_NAME} belongs to another run ({what}); it was not used"
        )


def train(config: TrainConfig, out: str | Path, argv: list[str] | None = None) -> dict[str, Any]:
    """Train one run into the folder ``out`` and return its summary.

    The folder receives ``config.json`` (the config, the resolved algorithm keywords, the command
    and system info), ``episodes.csv``, ``progress.csv``, ``eval.csv``, periodic checkpoints,
    ``model.zip`` and, once training has finished, ``summary.json``.

    An unfinished run in ``out`` with the same config resumes from its last checkpoint (rows
    logged after it are written again, identically); a finished run is returned untouched; a
    run with another config is an error.
    """
    code_identity()  # the code this process imported, before a teacher's hours of training
    out = Path(out)
    state = run_state(out)
    if state in ("resumable", "finished"):
        # A "started" run (killed or crashed before its first checkpoint) holds nothing to
        # resume and is started afresh, so a corrected command may reuse its folder.
        _check_same_config(config, out)
    if state == "finished":
        return json.loads((out / "summary.json").read_text())
    _check_out(out)
    check_runnable(config)  # bad input is an error before anything is written
    # One writer per folder, for the whole run; a second process gets a one-line error.
    with RunLock(out):
        return _train_locked(config, out, argv)


def _train_locked(config: TrainConfig, out: Path, argv: list[str] | None) -> dict[str, Any]:
    state = run_state(out)  # again: another writer may have finished it before we got the lock
    if state in ("resumable", "finished"):
        _check_same_config(config, out)
    if state == "finished":
        return json.loads((out / "summary.json").read_text())
    if state == "started" and (out / "model.zip").exists():
        # model.zip is written only after the last step: these are a finished run's files.
        raise ValueError(
            f"{out} holds a finished run's model.zip and logs but no summary.json; restore "
            "summary.json, or delete the folder to train again (nothing was changed)"
        )
    if config.teacher_steps:  # the run's own teacher first (it resumes, or is finished)
        train(own_teacher(config), out / TEACHER_FOLDER)
    student = student_config(config, out)
    taught = teacher_steps(student)  # loads the teacher's model: once per start
    checkpoint = read_checkpoint(out / CHECKPOINT_NAME) if state == "resumable" else None
    if checkpoint is not None:
        _check_checkpoint_identity(checkpoint, config, out)
    torch.set_num_threads(config.threads)
    set_random_seed(config.seed)

    venv, model, guidance, p_full, kwargs = build(student)
    if checkpoint is not None:
        _check_same_algorithm_class(model, out)
    batch = getattr(model, "n_steps", 0) * config.n_envs
    if ALGORITHMS[config.algo].on_policy and config.steps % batch and checkpoint is None:
        iterations = config.total_iterations(model.n_steps)
        print(
            f"grl train: note: --steps {config.steps} is not a multiple of the batch of {batch} "
            f"steps; the run trains {iterations} iteration(s), {iterations * batch} steps",
            file=sys.stderr,
        )
    if checkpoint is None:
        for name in RUN_FILES:  # a run killed before its first checkpoint starts afresh
            path = out / name
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
        record = config.to_dict()
        record["_meta"] = {
            "algorithm_kwargs": _jsonable(kwargs),
            "history": history_options(config),
            "schedule": repr(guidance.schedule) if guidance else None,
            "command": argv,
            "system": system_info(),
            "copos_mode": getattr(model, "mode", None),
            "algorithm_class": f"{type(model).__module__}:{type(model).__qualname__}",
            "baseline_style": baseline_style(config.algo, config.algo_kwargs),
            # a task outside the registry trains on generic defaults: say so in the record
            "task_defaults": "registry" if registered(config.task) else "generic",
            "method": dataclasses.asdict(get_method(config.regime)),
            # the teacher's steps count in the run's budget (docs/methods.md)
            "teacher_steps": taught,
        }
        (out / "config.json").write_text(json.dumps(record, indent=2) + "\n")

    logger = RunLogger(out, p_full, config.report_gamma, config.progress_interval)
    evaluation = PeriodicEvaluation(
        out,
        lambda: make_test_env(config),
        config.eval_interval,
        config.eval_episodes,
        config.seed,
        config.report_gamma,
    )
    checkpointer = Checkpointer(
        out / CHECKPOINT_NAME,
        config.checkpoint_interval,
        config.to_dict(),
        {"logger": logger, "evaluation": evaluation},
    )
    if checkpoint is not None:
        _check_same_teacher(out, taught)
        model = _resume(model, venv, checkpoint, out, logger, evaluation, checkpointer)
        if get_method(config.regime).teacher:
            # the teacher's folder as this start names it (the saved path may be relative to
            # the directory the run was first started from)
            model.teacher = str(student.teacher)
    # The algorithm's own metrics (train/kl, train/eta, ...): one CSV per start of the process,
    # so a resumed run keeps the log of the part before the kill.
    model.set_logger(run_sb3_logger(out, model.num_timesteps, config.tensorboard))
    callbacks = [evaluation, checkpointer, *([guidance] if guidance else []), logger]
    remaining = config.steps - model.num_timesteps
    start = time.perf_counter()
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=callbacks,
            progress_bar=config.progress_bar,
            reset_num_timesteps=checkpoint is None,
        )
    wall = time.perf_counter() - start
    model.save(out / "model.zip")
    venv.close()
    episodes = pd.read_csv(out / "episodes.csv")
    summary = {
        "task": config.task,
        "algo": config.algo,
        "regime": config.regime,
        "seed": config.seed,
        "steps": int(model.num_timesteps),
        "episodes": len(episodes),
        "last40_return": last40(episodes["return"].tolist()),
        "last40_discounted_return": last40(episodes["discounted_return"].tolist()),
        "resumed_from_step": None if checkpoint is None else checkpoint["num_timesteps"],
        "wall_time_s": round(wall, 2),
        "steps_per_s": round(remaining / wall, 1) if wall > 0 and remaining > 0 else None,
        "teacher_steps": taught,
        # the code of the session that finished the run (config.json has the one that began it)
        "code": dict(zip(("git_commit", "git_dirty"), code_identity())),
    }
    # Written last and atomically: its presence marks the run finished.
    tmp = out / f"summary.json.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(out / "summary.json")
    (out / CHECKPOINT_NAME).unlink(missing_ok=True)
    return summary


def _check_same_algorithm_class(model, out: Path) -> None:
    """A run resumes with the class that started it: a default that changed since (e.g. an
    algorithm's ``baseline_style``) would otherwise continue it as another algorithm."""
    try:
        meta = json.loads((out / "config.json").read_text()).get("_meta") or {}
    except (OSError, ValueError):
        return
    started = meta.get("algorithm_class")
    here = f"{type(model).__module__}:{type(model).__qualname__}"
    if started and started != here:
        raise ValueError(
            f"{out} was started with {started} and this code trains its config with {here}; "
            f"it was not resumed{_started_by_other_code(out)}"
        )


def _started_by_other_code(out: Path) -> str:
    """``"; the run was started by guided_rl commit X, this is Y: ..."`` when the run folder's
    code differs from this one (a checkpoint holds the env stack of the code that wrote it)."""
    try:
        meta = json.loads((out / "config.json").read_text()).get("_meta") or {}
    except (OSError, ValueError):
        return ""
    started = (meta.get("system") or {}).get("git_commit")
    here = system_info()["git_commit"]
    if not started or started == here:
        return ""
    return (
        f"; the run was started by guided_rl commit {started[:12]} and this is "
        f"{(here or 'an unknown commit')[:12]}: resume it with the code that started it"
    )


def _resume(model, venv, checkpoint, out: Path, logger, evaluation, checkpointer):
    """Load a checkpoint into freshly built objects (the logs are cut back to it only once
    everything has loaded: a checkpoint that does not fit leaves the folder as it was)."""
    # force_reset=False keeps the pending observation: the restored envs continue from it.
    model = type(model).load(
        io.BytesIO(checkpoint["model"]), env=venv, device="cpu", force_reset=False
    )
    if checkpoint["replay_buffer"] is not None:
        model.replay_buffer = pickle.loads(checkpoint["replay_buffer"])
    restore_unsaved_model_state(model, checkpoint.get("unsaved_model_state", {}))
    if len(checkpoint["envs"]) != venv.num_envs:
        raise ValueError(
            f"checkpoint has {len(checkpoint['envs'])} envs, the config {venv.num_envs}"
        )
    for env, state in zip(venv.envs, checkpoint["envs"]):
        try:
            restore_env_state(env, state)
        except ValueError as error:
            raise ValueError(f"{error}{_started_by_other_code(out)}") from None
    for name, rows in checkpoint["rows"].items():
        truncate_csv(out / name, rows)
    logger.resume_from(checkpoint["callbacks"]["logger"])
    evaluation.resume_from(checkpoint["callbacks"]["evaluation"])
    checkpointer.next_checkpoint = checkpoint["next_checkpoint"]
    restore_rng_state(model, checkpoint["rng"])
    return model
