"""The run folder's logs: ``episodes.csv`` and ``progress.csv``.

The columns are described in ``docs/guidance.md``, "What is logged".

Rows are flushed as they are written, so an interrupted run keeps every finished episode.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from guided_rl.guidance.callback import partial_count

EPISODE_FIELDS = ("step", "return", "discounted_return", "length", "full_share", "p_full")
PROGRESS_FIELDS = (
    "step",
    "iteration",
    "p_full",
    "full_share",
    "entropy",
    "last40_return",
    "last40_discounted_return",
)


class CsvLog:
    """A CSV file written row by row and flushed at once; ``resume`` appends to it."""

    def __init__(self, path: Path, fields: tuple[str, ...], resume: bool = False):
        self.path = path
        self.fields = fields
        self.rows = 0
        if resume:
            with open(path, newline="") as f:
                self.rows = sum(1 for _ in f) - 1
            self._file = open(path, "a", newline="")
            self._writer = csv.writer(self._file, lineterminator="\n")
        else:
            self._file = open(path, "w", newline="")
            self._writer = csv.writer(self._file, lineterminator="\n")
            self._writer.writerow(fields)
            self._file.flush()

    def write(self, row: dict) -> None:
        self._writer.writerow([row[f] for f in self.fields])
        self._file.flush()
        self.rows += 1

    def close(self) -> None:
        self._file.close()


def policy_entropy(model, observations: np.ndarray) -> float:
    """Mean entropy of the policy over ``observations`` (a Monte-Carlo estimate for SAC; a
    recurrent policy's at the memory it had at each sample, from its rollout buffer)."""
    obs = th.as_tensor(observations, device=model.device)
    with th.no_grad():
        if hasattr(model, "actor") and hasattr(model.actor, "action_log_prob"):
            # Squashed Gaussian (SAC): no closed form; -E[log pi(a|s)] with a ~ pi(.|s).
            _, log_prob = model.actor.action_log_prob(obs)
            return float(-log_prob.mean())
        if hasattr(model.policy, "lstm_actor"):
            entropy = _recurrent_distribution(model, obs).entropy()
        else:
            entropy = model.policy.get_distribution(obs).entropy()
        if entropy.ndim > 1:
            entropy = entropy.sum(dim=-1)
        return float(entropy.mean())


def _recurrent_distribution(model, obs: th.Tensor):
    """The action distribution of a recurrent (sb3-contrib) policy at every sample of its
    rollout buffer: each sample a sequence of one step from the LSTM state stored with it."""
    buffer = model.rollout_buffer

    def per_sample(states: np.ndarray) -> th.Tensor:  # (T, layers, E, H) -> (layers, T*E, H)
        layers, hidden = states.shape[1], states.shape[3]
        flat = states.transpose(1, 0, 2, 3).reshape(layers, -1, hidden)
        return th.as_tensor(flat, device=model.device)

    states = (per_sample(buffer.hidden_states_pi), per_sample(buffer.cell_states_pi))
    starts = th.as_tensor(buffer.episode_starts.reshape(-1), device=model.device)
    distribution, _ = model.policy.get_distribution(obs, states, starts)
    return distribution


class RunLogger(BaseCallback):
    """Write one row per training episode and one per iteration (or every few thousand steps).

    Args:
        run_dir: the run folder.
        p_full: returns the current ``p_full`` (the guidance schedule's, or the regime's 1 / 0).
        report_gamma: discount of ``discounted_return``.
        progress_interval: off-policy only, steps between progress rows.
    """

    def __init__(
        self,
        run_dir: Path,
        p_full: Callable[[], float],
        report_gamma: float = 0.95,
        progress_interval: int = 5000,
    ):
        super().__init__()
        self.run_dir = Path(run_dir)
        self._p_full = p_full
        self.report_gamma = report_gamma
        self.progress_interval = progress_interval
        self.returns: list[float] = []
        self.discounted_returns: list[float] = []
        self._resume_state: dict | None = None

    def get_state(self) -> dict:
        """Running sums of the unfinished episodes and the row counts (for checkpoints)."""
        return {
            "ret": self._ret.copy(),
            "disc": self._disc.copy(),
            "discount": self._discount.copy(),
            "len": self._len.copy(),
            "next_progress": self._next_progress,
            "rows": {"episodes.csv": self._episodes.rows, "progress.csv": self._progress.rows},
        }

    def resume_from(self, state: dict) -> None:
        """Continue the logs of a checkpointed run (the CSVs are already truncated to it)."""
        self._resume_state = state

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self.on_policy = isinstance(self.model, OnPolicyAlgorithm)
        state = self._resume_state
        resume = state is not None
        self._episodes = CsvLog(self.run_dir / "episodes.csv", EPISODE_FIELDS, resume)
        self._progress = CsvLog(self.run_dir / "progress.csv", PROGRESS_FIELDS, resume)
        if resume:
            self._ret, self._disc = state["ret"].copy(), state["disc"].copy()
            self._discount, self._len = state["discount"].copy(), state["len"].copy()
            self._next_progress = state["next_progress"]
            with open(self._episodes.path, newline="") as f:
                rows = list(csv.DictReader(f))
            self.returns = [float(r["return"]) for r in rows]
            self.discounted_returns = [float(r["discounted_return"]) for r in rows]
        else:
            self._ret = np.zeros(n)
            self._disc = np.zeros(n)
            self._discount = np.ones(n)
            self._len = np.zeros(n, dtype=int)
            self._next_progress = self.progress_interval

    def _on_step(self) -> bool:
        rewards = np.asarray(self._task_rewards(), dtype=float)
        dones = self.locals["dones"]
        infos = self.locals["infos"]
        self._ret += rewards
        self._disc += self._discount * rewards
        self._discount *= self.report_gamma
        self._len += 1
        for i in np.flatnonzero(dones):
            episode = infos[i].get("grl_episode", {})
            self._episodes.write(
                {
                    "step": self.num_timesteps,
                    "return": float(self._ret[i]),
                    "discounted_return": float(self._disc[i]),
                    "length": int(self._len[i]),
                    "full_share": episode.get("full_share", float("nan")),
                    "p_full": self._p_full(),
                }
            )
            self.returns.append(float(self._ret[i]))
            self.discounted_returns.append(float(self._disc[i]))
            self._ret[i] = self._disc[i] = 0.0
            self._discount[i] = 1.0
            self._len[i] = 0
        if not self.on_policy and self.num_timesteps >= self._next_progress:
            self._next_progress += self.progress_interval
            buffer = self.model.replay_buffer
            size = buffer.buffer_size if buffer.full else buffer.pos
            recent = buffer.observations[max(0, size - 1000) : size].reshape(-1, *buffer.obs_shape)
            full_share = getattr(buffer, "full_share", self._p_full())
            self._write_progress(recent, self.num_timesteps // self.progress_interval, full_share)
        return True

    def _task_rewards(self):
        """This step's rewards as the task paid them: an algorithm that trains on scaled
        rewards (PPO behind reward normalisation) collects from an env that keeps the originals
        (``get_original_reward``, as SB3's ``VecNormalize``); the logs never show the scaled ones."""
        env = self.locals.get("env")
        if getattr(type(env), "get_original_reward", None) is not None:
            return env.get_original_reward()
        return self.locals["rewards"]

    def _on_rollout_end(self) -> None:
        if not self.on_policy:
            return
        buffer = self.model.rollout_buffer
        obs = buffer.observations.reshape(-1, *buffer.obs_shape)
        iteration = self.num_timesteps // (self.model.n_steps * self.training_env.num_envs) - 1
        acted = getattr(self.model, "rollout_full_share", None)  # a student: its teacher's
        if acted is not None:
            full_share = float(acted)
        elif self.training_env.get_attr("include_flag")[0]:
            full_share = float((obs[:, 0] == 1.0).mean())  # measured on the samples themselves
        else:
            n_steps = self.model.n_steps
            full_share = 1.0 - partial_count(n_steps, self._p_full()) / n_steps
        self._write_progress(obs, iteration, full_share)

    def _write_progress(self, observations: np.ndarray, iteration: int, full_share: float) -> None:
        entropy = policy_entropy(self.model, observations) if len(observations) else float("nan")
        self.logger.record("rollout/policy_entropy", entropy)
        row = {
            "step": self.num_timesteps,
            "iteration": iteration,
            "p_full": self._p_full(),
            "full_share": full_share,
            "entropy": entropy,
            "last40_return": last40(self.returns),
            "last40_discounted_return": last40(self.discounted_returns),
        }
        self._progress.write(row)
        for name in ("p_full", "full_share", "last40_return", "last40_discounted_return"):
            self.logger.record(f"grl/{name}", row[name])  # SB3's CSV and TensorBoard

    def _on_training_end(self) -> None:
        self._episodes.close()
        self._progress.close()


def last40(values: list[float]) -> float:
    """Mean of the last 40 values (the thesis's table metric); NaN when there are none."""
    return float(np.mean(values[-40:])) if values else float("nan")
