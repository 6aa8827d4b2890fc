"""Non-finite values from a task are caught where they enter, with the task, step and field."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np


class NonFiniteValue(ValueError):
    """A task returned NaN or ±inf."""


class FiniteCheck(gym.Wrapper):
    """Raise :class:`NonFiniteValue` naming the task, the step of the episode and the field
    (``observation``, ``reward``, ``info["full_obs"]``) when a task returns NaN or ±inf; without
    it a user's env fails deep inside torch ("invalid values: nan") with nothing to go on."""

    def __init__(self, env: gym.Env, name: str):
        super().__init__(env)
        self.name = name
        self._step = 0

    def _check(self, field: str, value: Any) -> None:
        # Hot path (every step): a finite sum proves every element finite (NaN and ±inf
        # propagate), and costs a third of ``isfinite(...).all()``; only a non-finite sum (or an
        # overflow of finite values) takes the exact look.
        if isinstance(value, float):
            if math.isfinite(value):
                return
        elif math.isfinite(np.sum(value)):
            return
        array = np.asarray(value, dtype=np.float64)
        if np.isfinite(array).all():
            return
        bad = np.flatnonzero(~np.isfinite(array.ravel()))[:5].tolist()
        where = "reset" if self._step == 0 else f"step {self._step} of the episode"
        dims = f" (dims {bad})" if array.ndim else ""
        raise NonFiniteValue(f"task {self.name} returned a non-finite {field} at {where}{dims}")

    def _check_views(self, obs: Any, info: dict[str, Any]) -> None:
        self._check("observation", obs)
        if "full_obs" in info:
            self._check('info["full_obs"]', info["full_obs"])

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._step = 0
        self._check_views(obs, info)
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._step += 1
        self._check("reward", reward)
        self._check_views(obs, info)
        return obs, reward, terminated, truncated, info
