"""Periodic evaluation on the test view (partial, flag 0), logged to ``eval.csv``."""

from __future__ import annotations

import random
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from guided_rl.experiments.loading import POLICIES
from guided_rl.experiments.logging import CsvLog

EVAL_FIELDS = (
    "step",
    "policy",
    "episodes",
    "mean_return",
    "std_return",
    "mean_discounted_return",
    "mean_length",
)


def episode_results(
    model,
    env: gym.Env,
    episodes: int,
    deterministic: bool,
    seed: int,
    gamma: float = 0.95,
    on_step: Callable[[int, np.ndarray, dict, np.ndarray], None] | None = None,
) -> dict[str, list[float]]:
    """Per-episode ``return``, ``discounted_return`` and ``length`` of ``model`` on ``env``
    (episodes seeded ``seed``, ``seed + 1``, ...). ``on_step(episode, obs, info, action)``, if
    given, sees every step before it is taken: the observation the action was chosen on and
    the ``info`` that came with it (from ``reset`` or the step before)."""
    returns, discounted, lengths = [], [], []
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        done, ret, disc, discount, length = False, 0.0, 0.0, 1.0, 0
        state, start = None, np.ones(1, bool)  # a recurrent policy's memory, reset per episode
        while not done:
            action, state = model.predict(
                obs, state=state, episode_start=start, deterministic=deterministic
            )
            if on_step is not None:
                on_step(i, obs, info, action)
            start = np.zeros(1, bool)
            obs, reward, terminated, truncated, info = env.step(action)
            ret += float(reward)
            disc += discount * float(reward)
            discount *= gamma
            length += 1
            done = terminated or truncated
        returns.append(ret)
        discounted.append(disc)
        lengths.append(length)
    return {"return": returns, "discounted_return": discounted, "length": lengths}


def evaluation_seed(run_seed: int) -> int:
    """Seed of the first evaluation episode of a run: the same fixed episodes at every
    evaluation, chosen by the run's seed only."""
    return 10_000 + 1000 * run_seed


def seed_policy_sampling(seed: int) -> None:
    """Fix the generators a stochastic policy samples from, so an evaluation is reproducible
    on its own (``grl eval`` replays the run's evaluations)."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def evaluate(
    model, env: gym.Env, episodes: int, deterministic: bool, seed: int, gamma: float = 0.95
) -> dict[str, float]:
    """Run ``episodes`` episodes of ``model`` on ``env`` (seeded ``seed``, ``seed + 1``, ...)."""
    seed_policy_sampling(seed)
    results = episode_results(model, env, episodes, deterministic, seed, gamma)
    return {
        "episodes": episodes,
        "mean_return": float(np.mean(results["return"])),
        "std_return": float(np.std(results["return"])),
        "mean_discounted_return": float(np.mean(results["discounted_return"])),
        "mean_length": float(np.mean(results["length"])),
    }


class PeriodicEvaluation(BaseCallback):
    """Every ``interval`` steps (at an iteration boundary) and at the last step, evaluate the
    deterministic and the stochastic policy.

    The evaluation leaves the training RNGs as it found them, so a run with evaluation trains
    exactly like one without, and a resumed run evaluates at the same points.
    """

    def __init__(
        self,
        run_dir: Path,
        make_env: Callable[[], gym.Env],
        interval: int,
        episodes: int,
        seed: int,
        gamma: float = 0.95,
    ):
        super().__init__()
        self.run_dir = Path(run_dir)
        self.make_env = make_env
        self.interval = interval
        self.episodes = episodes
        self.seed = seed
        self.gamma = gamma
        self.next_eval = interval
        self._resume: dict | None = None
        self._env: gym.Env | None = None
        self._last_step: int | None = None

    def get_state(self) -> dict:
        return {"next_eval": self.next_eval, "rows": {"eval.csv": self._log.rows}}

    def resume_from(self, state: dict) -> None:
        self._resume = state

    def _on_training_start(self) -> None:
        resume = self._resume is not None
        if resume:
            self.next_eval = self._resume["next_eval"]
        self._log = CsvLog(self.run_dir / "eval.csv", EVAL_FIELDS, resume)

    def _on_rollout_start(self) -> None:
        if self.num_timesteps < self.next_eval:
            return
        self.next_eval += self.interval
        self._evaluate()

    def _evaluate(self) -> None:
        if self._env is None:
            self._env = self.make_env()
        saved = torch.get_rng_state(), np.random.get_state(), random.getstate()
        # Each evaluation sees the same fixed episodes: seeds depend on the run seed only.
        for policy, deterministic in POLICIES.items():
            result = evaluate(
                self.model,
                self._env,
                self.episodes,
                deterministic,
                seed=evaluation_seed(self.seed),
                gamma=self.gamma,
            )
            self._log.write({"step": self.num_timesteps, "policy": policy, **result})
            self.logger.record(f"eval/{policy}_return", result["mean_return"])
        self._last_step = self.num_timesteps
        torch.set_rng_state(saved[0])
        np.random.set_state(saved[1])
        random.setstate(saved[2])

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        # The trained policy is evaluated too (the periodic points come before iterations, so
        # the last one would otherwise be an iteration short of the end).
        if self._last_step != self.num_timesteps:
            self._evaluate()
        self._log.close()
        if self._env is not None:
            self._env.close()
