"""The vectorized env grl trains on: SB3's ``DummyVecEnv`` without a deep copy per step.

``DummyVecEnv.step_wait`` returns ``deepcopy(infos)``, which on grl's tasks copies every step's
``full_obs`` / ``partial_obs`` histories a second time (about an eighth of a RockSample run's
time, issue 9). The copy guards against envs that hand out the same ``info`` dict or array
twice. The envs grl builds never do: :class:`~guided_rl.wrappers.history.HistoryObservation`
puts fresh copies of both histories into a fresh ``info`` at every step and reset, and
``terminal_observation`` is its freshly emitted observation. So a shallow copy of each dict
(which keeps SB3's own keys, ``TimeLimit.truncated`` and ``terminal_observation``, from
aliasing the env's dict) gives the same numbers without the cost.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn


class SharedInfoVecEnv(DummyVecEnv):
    """``DummyVecEnv`` whose ``step_wait`` copies each ``info`` dict shallowly, not deeply.

    Only for envs that return a fresh ``info`` with fresh arrays at every step, as every env
    wrapped in ``HistoryObservation`` does (see the module docstring).
    """

    def step_wait(self) -> VecEnvStepReturn:
        for i, env in enumerate(self.envs):
            obs, self.buf_rews[i], terminated, truncated, info = env.step(self.actions[i])
            info = dict(info)
            done = terminated or truncated
            self.buf_dones[i] = done
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = env.reset()
            self.buf_infos[i] = info
            self._save_obs(i, obs)
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            list(self.buf_infos),
        )
