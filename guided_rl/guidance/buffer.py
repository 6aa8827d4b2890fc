"""Replay buffer for guided off-policy learning (``docs/guidance.md``, "Mixing").

Transitions come from :class:`~guided_rl.wrappers.history.HistoryObservation` with
``record_transitions=True``, which puts both renderings of the observation and of the next
observation into ``info["grl_transition"]``, with the mode the agent acted in.

- ``mixing="step"`` (the thesis): a transition is stored in the mode drawn for it before the
  step, so its observation and next observation are always rendered in the same mode.
- ``mixing="sample"`` (beyond the thesis): both renderings are stored and every sampled
  transition of a minibatch is rendered full with probability ``p_full`` *at sampling time*.
  This removes the lag of a long buffer that still holds full samples long after ``p_full``
  reached 0 (thesis §3.2.2).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

MIXINGS = ("step", "sample")


class GuidedReplayBuffer(ReplayBuffer):
    """A :class:`~stable_baselines3.common.buffers.ReplayBuffer` that stores GRL transitions.

    Args (beyond ``ReplayBuffer``'s):
        mixing: ``"step"`` or ``"sample"`` (see the module docstring).

    Attributes:
        p_full: probability of rendering a sampled transition full (``mixing="sample"``); set by
            :class:`~guided_rl.guidance.callback.GuidanceCallback` every step.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        mixing: str = "step",
    ):
        if mixing not in MIXINGS:
            raise ValueError(f"unknown replay mixing {mixing!r}; expected one of {MIXINGS}")
        if optimize_memory_usage:
            raise ValueError("GuidedReplayBuffer does not support optimize_memory_usage=True")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.mixing = mixing
        self.p_full = 1.0
        # Mode each transition was acted in (True = full): shows how many full samples a long
        # buffer still holds.
        self.full_modes = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        if mixing == "sample":
            # observations/next_observations hold the full renderings, these the partial ones.
            self.partial_observations = np.zeros_like(self.observations)
            self.partial_next_observations = np.zeros_like(self.next_observations)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        transitions = [info.get("grl_transition") for info in infos]
        if any(t is None for t in transitions):
            raise ValueError(
                'GuidedReplayBuffer needs info["grl_transition"]: build the env with '
                "HistoryObservation(..., record_transitions=True) and train with GuidanceCallback"
            )
        full = np.array([t["mode"] == "full" for t in transitions])
        self.full_modes[self.pos] = full
        if self.mixing == "sample":
            self.partial_observations[self.pos] = np.stack([t["obs_partial"] for t in transitions])
            self.partial_next_observations[self.pos] = np.stack(
                [t["next_partial"] for t in transitions]
            )
            obs = np.stack([t["obs_full"] for t in transitions])
            next_obs = np.stack([t["next_full"] for t in transitions])
        else:
            obs = np.stack(
                [t["obs_full"] if f else t["obs_partial"] for t, f in zip(transitions, full)]
            )
            next_obs = np.stack(
                [t["next_full"] if f else t["next_partial"] for t, f in zip(transitions, full)]
            )
        super().add(obs, next_obs, action, reward, done, infos)

    @property
    def full_share(self) -> float:
        """Share of stored transitions that were acted on in full mode."""
        size = self.buffer_size if self.full else self.pos
        return float(self.full_modes[:size].mean()) if size else 0.0

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> ReplayBufferSamples:
        if self.mixing == "step":
            return super()._get_samples(batch_inds, env=env)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        render_full = (np.random.random(len(batch_inds)) < self.p_full)[:, None]
        obs = np.where(
            render_full,
            self.observations[batch_inds, env_indices],
            self.partial_observations[batch_inds, env_indices],
        )
        next_obs = np.where(
            render_full,
            self.next_observations[batch_inds, env_indices],
            self.partial_next_observations[batch_inds, env_indices],
        )
        data = (
            self._normalize_obs(obs, env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(next_obs, env),
            (
                self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
            ).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
        )
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))
