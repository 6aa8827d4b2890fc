"""The critic's privileged input, appended to the actor's observation (docs/methods.md).

:class:`CriticObservation` wraps a :class:`~guided_rl.wrappers.history.HistoryObservation` and
emits ``[actor observation | extra]``, where ``extra`` is what an asymmetric critic reads
besides (or instead of) the actor's observation:

- ``"full_history"``: the full rendering of the history (flags 1, every view full);
- ``"history_and_view"``: the *partial* rendering of the history followed by the full view of
  the current step (the newest full frame's view): the history-state input ``(h, s)`` of an
  unbiased asymmetric critic, whatever the actor's samples are (a guided actor's full samples
  hold the full history in the actor's part, which is not ``h``).

With ``hidden=True`` (test environments) the extra part is zeros: a test episode carries no
privileged value in any dimension, whatever the policy reads. Which part the actor and the
critic read is the policy's business (:mod:`guided_rl.algos.asymmetric`).

The wrapper keeps no state of its own: the extra part is rendered from the history's, so a
checkpoint of the history wrapper restores it too.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from guided_rl.wrappers.history import HistoryObservation

Extra = Literal["full_history", "history_and_view"]
EXTRAS: tuple[str, ...] = ("full_history", "history_and_view")


class CriticObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Emit ``[history observation | critic extra]`` (see the module docstring).

    Args:
        env: a :class:`HistoryObservation` (directly: the extra is rendered from its state).
        extra: ``"full_history"`` or ``"history_and_view"``.
        hidden: write zeros instead of the extra (test time).

    Attributes:
        actor_size: the length of the history part (the first ``actor_size`` entries).
    """

    def __init__(self, env: HistoryObservation, extra: Extra, hidden: bool = False):
        gym.utils.RecordConstructorArgs.__init__(self, extra=extra, hidden=hidden)
        if not isinstance(env, HistoryObservation):
            raise TypeError(
                f"CriticObservation wraps a HistoryObservation, got {type(env).__name__}"
            )
        if extra not in EXTRAS:
            raise ValueError(f"unknown critic extra {extra!r}; expected one of {EXTRAS}")
        gym.Wrapper.__init__(self, env)
        self.history = env
        self.extra = extra
        self.hidden = bool(hidden)
        space = env.observation_space
        self.actor_size = int(space.shape[0])
        low, high = self._render(space.low, space.low), self._render(space.high, space.high)
        self.observation_space = spaces.Box(
            low=np.concatenate([space.low, np.minimum(low, 0.0)]),
            high=np.concatenate([space.high, np.maximum(high, 0.0)]),
            dtype=np.float32,
        )
        self.extra_size = int(low.shape[0])

    # ------------------------------------------------------------------ rendering
    def _render(self, full_history: np.ndarray, partial_history: np.ndarray) -> np.ndarray:
        """The extra part for the two renderings of a history (flat), before hiding."""
        full_history = np.asarray(full_history, np.float32)
        if self.extra == "full_history":
            return full_history
        view = self.history.newest_view(full_history)
        return np.concatenate([np.asarray(partial_history, np.float32), view])

    def _with_extra(
        self, obs: np.ndarray, histories: tuple[np.ndarray, np.ndarray] | None = None
    ) -> np.ndarray:
        """``[obs | extra]`` (a fresh array); ``histories`` = (full, partial) renderings of
        another step than the current one (a recorded transition's), else the current step's."""
        if self.hidden:  # test envs: nothing to render
            extra = np.zeros(self.extra_size, np.float32)
        else:
            if histories is None:
                current = self.history._histories
                histories = (current["full"].ravel(), current["partial"].ravel())
            extra = self._render(*histories)
        return np.concatenate([np.asarray(obs, np.float32), extra])

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._with_extra(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        transition = info.get("grl_transition")
        if transition is not None:
            # What a guided replay buffer stores must have the critic's part too.
            before = (transition["obs_full"], transition["obs_partial"])
            after = (transition["next_full"], transition["next_partial"])
            for key in ("obs_full", "obs_partial"):
                transition[key] = self._with_extra(transition[key], before)
            for key in ("next_full", "next_partial"):
                transition[key] = self._with_extra(transition[key], after)
        return self._with_extra(obs), reward, terminated, truncated, info

    def render_observation(self, mode: Literal["full", "partial"] | None = None) -> np.ndarray:
        """:meth:`HistoryObservation.render_observation` with the extra part appended."""
        return self._with_extra(self.history.render_observation(mode))
