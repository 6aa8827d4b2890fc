"""A privileged state of any shape, turned into the library's task contract.

Many environments expose their Markov state in another form than the observation: POPGym's
have ``get_state()`` and ``state_space``, simulators their internal state.
:class:`PrivilegedState` makes such an env a task of the library (docs/methods.md, "A
privileged state of any shape"):

* ``reset``/``step`` return the **partial view** ``[obs, zeros]``;
* ``info["full_obs"]`` holds the **full view** ``[obs, state]`` of the same step.

Both are flat ``float32`` vectors of one length: observation and state are flattened with
Gymnasium's ``spaces.flatten`` (a ``Discrete`` value becomes one-hot, a ``Tuple`` the
concatenation of its parts), so GRL, the asymmetric critics and a teacher all work on it.

Example (POPGym as the optional extra ``popgym``)::

    >>> import gymnasium as gym, popgym  # doctest: +SKIP
    >>> env = PrivilegedState(gym.make("popgym-RepeatPreviousEasy-v0"))  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["PrivilegedState"]


def _flat_box(space: spaces.Space) -> spaces.Box:
    flat = spaces.flatten_space(space)
    if not isinstance(flat, spaces.Box):
        raise ValueError(f"cannot flatten {space} into a vector")
    return flat


class PrivilegedState(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Partial view ``[obs, zeros]``, full view ``[obs, state]`` (see the module docstring).

    Args:
        env: the environment.
        get_state: returns the current state; default ``env.unwrapped.get_state``.
        state_space: the space of that state; default ``env.unwrapped.state_space``.
    """

    def __init__(
        self,
        env: gym.Env,
        get_state: Callable[[], Any] | None = None,
        state_space: spaces.Space | None = None,
    ):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        if get_state is None:
            get_state = getattr(base, "get_state", None)
        if state_space is None:
            state_space = getattr(base, "state_space", None)
        if not callable(get_state) or not isinstance(state_space, spaces.Space):
            raise ValueError(
                f"{base} has no get_state() and state_space (the POPGym convention): pass "
                "get_state= and state_space= to PrivilegedState"
            )
        self._get_state = get_state
        self._obs_space = env.observation_space
        self._state_space = state_space
        obs_box, state_box = _flat_box(env.observation_space), _flat_box(state_space)
        self._state_size = int(state_box.shape[0])
        low = np.concatenate([obs_box.low, np.minimum(state_box.low, 0.0)]).astype(np.float32)
        high = np.concatenate([obs_box.high, np.maximum(state_box.high, 0.0)]).astype(np.float32)
        self.observation_space = spaces.Box(low=low, high=high, dtype=np.float32)

    def _views(self, obs: Any, info: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        flat = np.asarray(spaces.flatten(self._obs_space, obs), np.float32)
        state = np.asarray(spaces.flatten(self._state_space, self._get_state()), np.float32)
        info["full_obs"] = np.concatenate([flat, state])
        return np.concatenate([flat, np.zeros(self._state_size, np.float32)]), info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._views(obs, info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        partial, info = self._views(obs, info)
        return partial, reward, terminated, truncated, info
