"""A trained run, back from its folder: ``guided_rl.load(RUN)`` and ``grl eval RUN``.

The model file holds everything the policy needs (COPOS's and the baselines-style TRPO/PPO's
observation filters live in the policy); the environment is rebuilt from the run's
``config.json``, history included, so inference is::

    run = guided_rl.load("runs/demo/guided")
    env = run.make_env()                      # the test view: partial, flag 0
    obs, _ = env.reset(seed=0)
    action, _ = run.model.predict(obs, deterministic=True)

A run that is still training (or was killed) loads from its last checkpoint.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from guided_rl.experiments.config import TrainConfig

VIEWS = ("test", "full", "partial")
POLICIES = {"deterministic": True, "stochastic": False}
"""The two ways a trained policy is played (``policy`` in eval.csv and grl_eval.csv), each
with ``predict``'s ``deterministic``: its most likely action, or a sample."""
EVAL_CSV = "grl_eval.csv"
EVAL_CSV_FIELDS = (
    "step",
    "source",
    "view",
    "policy",
    "episodes",
    "seed",
    "metric",
    "mean",
    "stderr",
    "mean_return",
    "mean_discounted_return",
    "mean_length",
)


@dataclass
class LoadedRun:
    """A run folder's trained model, its config and a factory for its environments."""

    path: Path
    config: TrainConfig
    model: Any
    step: int
    """Environment steps the loaded model was trained for."""
    source: str
    """``model.zip`` (finished run) or ``checkpoint.pkl`` (the last checkpoint)."""

    def make_env(self, view: str = "test", render_mode: str | None = None) -> gym.Env:
        """The task with the run's history wrapper: ``test`` (what the run is evaluated on:
        partial, flag 0; full for the ``full`` regime), ``full`` or ``partial``."""
        from guided_rl.experiments.train import make_env

        if view not in VIEWS:
            raise ValueError(f"unknown view {view!r}; choose one of {', '.join(VIEWS)}")
        if view == "test":
            from guided_rl.methods import get_method

            view = get_method(self.config.regime).test_view
        return make_env(self.config, view, render_mode=render_mode)

    @property
    def metric(self) -> str:
        """What the thesis reports for this task: ``return`` or ``discounted_return``."""
        from guided_rl.experiments.tasks import task_defaults

        return task_defaults(self.config.task).metric


def _import(path: str):
    module, name = path.split(":")
    return getattr(__import__(module, fromlist=[name]), name)


def load(run: str | Path) -> LoadedRun:
    """Load the run in folder ``run`` (``model.zip``, else its last checkpoint).

    Raises ``ValueError`` naming the folder when it holds no run, or a run with nothing
    trained yet.
    """
    from guided_rl.experiments.algorithms import ALGORITHMS, baseline_style
    from guided_rl.experiments.checkpoint import CHECKPOINT_NAME, read_checkpoint

    path = Path(run)
    config_file = path / "config.json"
    if not config_file.is_file():
        raise ValueError(f"{path} is not a run folder (no config.json)")
    record = json.loads(config_file.read_text())
    meta = record.pop("_meta", {}) or {}
    config = TrainConfig.from_dict(record)
    class_path = meta.get("algorithm_class") or ALGORITHMS[config.algo].class_path(
        baseline_style(config.algo, config.algo_kwargs)
    )
    cls = _import(class_path)
    if (path / "model.zip").is_file():
        model = cls.load(path / "model.zip", device="cpu")
        source = "model.zip"
    elif (path / CHECKPOINT_NAME).is_file():
        checkpoint = read_checkpoint(path / CHECKPOINT_NAME)
        model = cls.load(io.BytesIO(checkpoint["model"]), device="cpu")
        source = CHECKPOINT_NAME
    else:
        raise ValueError(f"{path} has no trained model yet (no model.zip, no {CHECKPOINT_NAME})")
    return LoadedRun(path, config, model, int(model.num_timesteps), source)


def check_episodes(episodes: Any) -> None:
    """Refuse an episode count that is not a positive integer (``--episodes``)."""
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"--episodes must be a positive integer, got {episodes!r}")


def evaluate_run(
    run: LoadedRun, episodes: int = 20, view: str = "test", seed: int | None = None
) -> list[dict[str, Any]]:
    """Play ``episodes`` episodes with the deterministic and with the stochastic policy; one
    row per policy with the mean and standard error of the task's metric. The default seeds
    are those of the run's own evaluations, so the first ``eval_episodes`` episodes reproduce
    the last row of ``eval.csv`` for a finished run."""
    from guided_rl.experiments.evaluation import episode_results, seed_policy_sampling

    check_episodes(episodes)
    first = first_episode_seed(run, seed)
    env = run.make_env(view)
    rows = []
    try:
        for policy, deterministic in POLICIES.items():
            seed_policy_sampling(first)  # as the run's own evaluations do
            results = episode_results(
                run.model, env, episodes, deterministic, first, run.config.report_gamma
            )
            values = np.asarray(results[run.metric])
            stderr = float(values.std(ddof=1) / math.sqrt(episodes)) if episodes > 1 else 0.0
            rows.append(
                {
                    "step": run.step,
                    "source": run.source,
                    "view": view,
                    "policy": policy,
                    "episodes": episodes,
                    "seed": first,
                    "metric": run.metric,
                    "mean": float(values.mean()),
                    "stderr": stderr,
                    "mean_return": float(np.mean(results["return"])),
                    "mean_discounted_return": float(np.mean(results["discounted_return"])),
                    "mean_length": float(np.mean(results["length"])),
                }
            )
    finally:
        env.close()
    return rows


def first_episode_seed(run: LoadedRun, seed: int | None = None) -> int:
    """The seed of the first episode ``evaluate_run`` plays: ``seed``, else the run's own."""
    from guided_rl.experiments.evaluation import evaluation_seed

    return evaluation_seed(run.config.seed) if seed is None else seed


def was_played(run: LoadedRun, episodes: int, view: str = "test", seed: int | None = None) -> bool:
    """Whether ``run.path/grl_eval.csv`` already holds both policies' rows of this model
    (its step and source) played for ``episodes`` on ``view`` from the same first seed."""
    path = run.path / EVAL_CSV
    if not path.is_file():
        return False
    wanted = (str(run.step), run.source, view, str(episodes), str(first_episode_seed(run, seed)))
    with path.open(newline="") as f:
        policies = {
            row.get("policy")
            for row in csv.DictReader(f)
            if tuple(row.get(k) for k in ("step", "source", "view", "episodes", "seed")) == wanted
        }
    return set(POLICIES) <= policies


def append_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """Append evaluation rows to ``path`` (header written once)."""
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=EVAL_CSV_FIELDS)
        if new:
            writer.writeheader()
        writer.writerows(rows)
