"""The SB3 callback that mixes full and partial samples (``docs/guidance.md``: "Schedules",
"Mixing", "Regimes").

It works with any SB3 / sb3-contrib algorithm and any number of vectorized environments, as long
as every environment is wrapped in :class:`~guided_rl.wrappers.history.HistoryObservation`.
The algorithm itself stays unaware of guidance.

- **On-policy** (PPO, TRPO, COPOS, ...): in iteration ``k`` with ``n_steps`` samples per
  environment, the first ``round(n_steps * (1 - p_full(k)))`` samples of every environment are
  partial and the rest full. The first sample of an iteration is the observation left over from
  the previous one; it is re-rendered at rollout start.
- **Off-policy** (SAC, ...): before every transition each environment draws its mode from
  Bernoulli(``p_full(num_timesteps)``) (``HistoryObservation`` in ``"mixed"`` mode), and a
  :class:`~guided_rl.guidance.buffer.GuidedReplayBuffer` stores observation and next
  observation in that mode (or mixes at sampling time).
"""

from __future__ import annotations

import math

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from guided_rl.guidance.buffer import GuidedReplayBuffer
from guided_rl.guidance.schedules import Schedule


def partial_count(n_steps: int, p_full: float) -> int:
    """Number of partial samples among ``n_steps``: ``round(n_steps * (1 - p_full))``.

    Rounds half up (Python's ``round`` rounds half to even, which would make the split depend
    on the parity of ``n_steps``).
    """
    return int(math.floor(n_steps * (1.0 - p_full) + 0.5))


class GuidanceCallback(BaseCallback):
    """Withdraw the full state on a schedule while an SB3 algorithm trains.

    Args:
        schedule: gives ``p_full`` from the iteration index (on-policy) or the environment step
            count (off-policy), e.g. ``LinearSchedule.until(total_iterations / 2)``.
        verbose: SB3 verbosity.

    Logged: ``guidance/p_full``, ``guidance/full_share`` (on-policy: share of full samples in
    the iteration; off-policy: share of full transitions held by the replay buffer).
    """

    def __init__(self, schedule: Schedule, verbose: int = 0):
        super().__init__(verbose)
        if not callable(schedule):
            raise TypeError(f"schedule must be a Schedule (callable), got {schedule!r}")
        self.schedule = schedule
        self.p_full = float(schedule(0))
        self._n_partial = 0
        self._rollout_step = 0
        self._env_mode: str | None = None

    # ------------------------------------------------------------------ setup
    def _on_training_start(self) -> None:
        env = self.training_env
        try:
            env.get_attr("frame_size")
        except AttributeError as err:
            raise ValueError(
                "GuidanceCallback needs every training environment wrapped in "
                "guided_rl.wrappers.HistoryObservation"
            ) from err
        if getattr(self.model, "_vec_normalize_env", None) is not None:
            raise ValueError(
                "GuidanceCallback does not support VecNormalize: it would normalise full and "
                "partial renderings with shared statistics"
            )
        if isinstance(self.model, OnPolicyAlgorithm):
            self.on_policy = True
        elif isinstance(self.model, OffPolicyAlgorithm):
            self.on_policy = False
            if not isinstance(self.model.replay_buffer, GuidedReplayBuffer):
                raise ValueError(
                    "guided off-policy training needs replay_buffer_class=GuidedReplayBuffer: a "
                    "plain ReplayBuffer would store observation and next observation in "
                    "different modes"
                )
            env.env_method("set_record_transitions", True)
            env.env_method("set_mode", "mixed")
            self._set_off_policy_p_full()
            if self.model.num_timesteps == 0:
                # The first observation was drawn before the callback knew the schedule (a
                # resumed run's pending observation was drawn under it already).
                self.model._last_obs = np.stack(env.env_method("render_observation", None))
                self.model._last_original_obs = self.model._last_obs
        else:
            raise ValueError(
                f"GuidanceCallback supports on- and off-policy SB3 algorithms, got {type(self.model)}"
            )

    # ------------------------------------------------------------------ on-policy
    def _iteration(self) -> int:
        per_iteration = self.model.n_steps * self.training_env.num_envs
        return self.model.num_timesteps // per_iteration

    def _set_env_mode(self, mode: str) -> None:
        if mode != self._env_mode:
            self.training_env.env_method("set_mode", mode)
            self._env_mode = mode

    def _mode_of_sample(self, index: int) -> str:
        return "full" if index >= self._n_partial else "partial"

    def _on_rollout_start(self) -> None:
        if not self.on_policy:
            return
        self.p_full = float(self.schedule(self._iteration()))
        self._n_partial = partial_count(self.model.n_steps, self.p_full)
        self._rollout_step = 0
        # Sample 0 is the observation left from the last iteration: render it anew.
        first = self._mode_of_sample(0)
        self.model._last_obs = np.stack(self.training_env.env_method("render_observation", first))
        # Step i produces sample i + 1.
        self._env_mode = None
        self._set_env_mode(self._mode_of_sample(1))
        self.logger.record("guidance/p_full", self.p_full)
        n_steps = self.model.n_steps
        self.logger.record("guidance/full_share", (n_steps - self._n_partial) / n_steps)

    # ------------------------------------------------------------------ off-policy
    def _set_off_policy_p_full(self) -> None:
        self.p_full = float(self.schedule(self.model.num_timesteps))
        self.training_env.env_method("set_p_full", self.p_full)
        self.model.replay_buffer.p_full = self.p_full

    def _on_step(self) -> bool:
        if self.on_policy:
            self._rollout_step += 1
            self._set_env_mode(self._mode_of_sample(self._rollout_step + 1))
        else:
            self._set_off_policy_p_full()
            if self.n_calls % 1000 == 0:
                self.logger.record("guidance/p_full", self.p_full)
                self.logger.record("guidance/full_share", self.model.replay_buffer.full_share)
        return True
