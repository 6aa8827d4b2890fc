"""A user's own task, outside the library: importing this module registers it (the way
``grl train --task tests.user_env:user-test/Beacon-v0`` finds it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Beacon(gym.Env):
    """Walk to a beacon whose side is shown only at the first step: the partial view hides it
    afterwards, ``info["full_obs"]`` always has it (the library's task contract)."""

    def __init__(self):
        self.observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(2)
        self._side = 1.0
        self._t = 0

    def _views(self):
        full = np.array([self._side, self._t / 10], np.float32)
        partial = full.copy()
        if self._t > 0:
            partial[0] = 0.0
        return partial, {"full_obs": full}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._side = float(self.np_random.choice([-1.0, 1.0]))
        self._t = 0
        return self._views()

    def step(self, action):
        self._t += 1
        reward = 1.0 if (action * 2 - 1) == self._side else 0.0
        obs, info = self._views()
        return obs, reward, False, self._t >= 10, info


if "user-test/Beacon-v0" not in gym.registry:
    gym.register("user-test/Beacon-v0", entry_point=Beacon)
