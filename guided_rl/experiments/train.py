"""One run: one config, one seed, one process, one run folder."""

from __future__ import annotations

import json
import platform
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv

from guided_rl.experiments.algorithms import ALGORITHMS, algorithm_kwargs
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.logging import RunLogger, last40
from guided_rl.experiments.tasks import task_defaults
from guided_rl.guidance.buffer import GuidedReplayBuffer
from guided_rl.guidance.callback import GuidanceCallback
from guided_rl.guidance.schedules import make_schedule
from guided_rl.wrappers.history import HistoryObservation


def history_options(config: TrainConfig) -> dict[str, Any]:
    """History wrapper options: the config's, else the task's defaults."""
    defaults = task_defaults(config.task)
    pick = lambda value, default: default if value is None else value  # noqa: E731
    return dict(
        length=pick(config.history_length, defaults.history_length),
        include_flag=pick(config.include_flag, defaults.include_flag),
        include_prev_action=pick(config.include_prev_action, defaults.include_prev_action),
    )


def make_env(config: TrainConfig, mode: str, record_transitions: bool = False) -> gym.Env:
    """The task wrapped in its history of frames, emitting ``mode`` (``"partial"`` at test time)."""
    env = gym.make(config.task, **config.env_kwargs)
    env = HistoryObservation(env, mode=mode, record_transitions=record_transitions,
                             **history_options(config))
    return Monitor(env)


def make_test_env(config: TrainConfig) -> gym.Env:
    """The evaluation env: partial view, flag 0 (full view only for the ``full`` regime)."""
    return make_env(config, "full" if config.regime == "full" else "partial")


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


def build(config: TrainConfig):
    """Build the vectorized env, the model and the callbacks of a run (no training)."""
    spec = ALGORITHMS[config.algo]
    guided = config.regime == "guided"
    env_mode = {"full": "full", "partial": "partial", "guided": "partial"}[config.regime]
    record = guided and not spec.on_policy

    def factory():
        return make_env(config, env_mode, record_transitions=record)

    venv = DummyVecEnv([factory] * config.n_envs)
    venv.seed(config.seed)
    action_space = venv.action_space
    if config.algo == "sac" and not isinstance(action_space, spaces.Box):
        raise ValueError(f"sac needs a continuous (Box) action space; {config.task} has {action_space}")
    cls, kwargs = algorithm_kwargs(
        config.algo, task_defaults(config.task), isinstance(action_space, spaces.Discrete),
        dict(config.algo_kwargs),
    )
    if record:
        kwargs["replay_buffer_class"] = GuidedReplayBuffer
        kwargs["replay_buffer_kwargs"] = {
            **kwargs.get("replay_buffer_kwargs", {}), "mixing": config.replay_mixing
        }
    with warnings.catch_warnings():
        # The thesis's batch 5000 is no multiple of its critic minibatch 64: that is intended.
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        model = cls("MlpPolicy", venv, seed=config.seed, device="cpu", verbose=0, **kwargs)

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
        constant = 1.0 if config.regime == "full" else 0.0
        p_full = lambda: constant  # noqa: E731
    return venv, model, guidance, p_full, kwargs


def system_info() -> dict[str, Any]:
    import gymnasium
    import sb3_contrib
    import stable_baselines3

    import guided_rl

    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "guided_rl": guided_rl.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
        "numpy": np.__version__,
    }


def train(config: TrainConfig, out: str | Path, argv: list[str] | None = None) -> dict[str, Any]:
    """Train one run into the folder ``out`` and return its summary.

    The folder receives ``config.json`` (the config, the resolved algorithm keywords, the command
    and system info), ``episodes.csv``, ``progress.csv``, ``model.zip`` and, once training has
    finished, ``summary.json``.
    """
    out = Path(out)
    if (out / "summary.json").exists():
        raise ValueError(f"{out} already holds a finished run (summary.json); choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(config.threads)
    set_random_seed(config.seed)

    venv, model, guidance, p_full, kwargs = build(config)
    record = config.to_dict()
    record["_meta"] = {
        "algorithm_kwargs": _jsonable(kwargs),
        "history": history_options(config),
        "schedule": repr(guidance.schedule) if guidance else None,
        "command": argv,
        "system": system_info(),
        "copos_mode": getattr(model, "mode", None),
    }
    (out / "config.json").write_text(json.dumps(record, indent=2) + "\n")

    logger = RunLogger(out, p_full, config.report_gamma, config.progress_interval)
    callbacks = [guidance, logger] if guidance else [logger]
    start = time.perf_counter()
    model.learn(total_timesteps=config.steps, callback=callbacks, progress_bar=config.progress_bar)
    wall = time.perf_counter() - start
    model.save(out / "model.zip")
    venv.close()

    summary = {
        "task": config.task,
        "algo": config.algo,
        "regime": config.regime,
        "seed": config.seed,
        "steps": int(model.num_timesteps),
        "episodes": len(logger.returns),
        "last40_return": last40(logger.returns),
        "last40_discounted_return": last40(logger.discounted_returns),
        "wall_time_s": round(wall, 2),
        "steps_per_s": round(model.num_timesteps / wall, 1) if wall > 0 else None,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
