"""Shared tiny fixtures: toy tasks that follow the guided_rl contract without physics."""

from __future__ import annotations

import os
import tempfile

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import guided_rl  # noqa: F401  (registers the tasks)

# Rates measured by `grl sweep --dry-run` go to a cache of the test session, never to the
# user's ~/.cache (subprocesses inherit it).
os.environ["GRL_CACHE_DIR"] = tempfile.mkdtemp(prefix="grl-test-cache-")


class ToyPOMDP(gym.Env):
    """A 4-dim random walk; dims ``hidden`` are zeroed in the observation (the partial view).

    The full view is ``[position, step/10, secret, 1]``; reward favours action 1 when the
    secret is positive, so the hidden dim matters. ``discrete`` picks Discrete(3) or Box(2).
    """

    metadata = {"render_modes": []}

    def __init__(self, discrete: bool = True, hidden=(2,), horizon: int = 12):
        self.discrete = discrete
        self.hidden = tuple(hidden)
        self.horizon = horizon
        self.observation_space = spaces.Box(-10.0, 10.0, (4,), np.float32)
        self.action_space = (
            spaces.Discrete(3) if discrete else spaces.Box(-1.0, 1.0, (2,), np.float32)
        )

    def _views(self):
        full = np.array([self.pos, self.t / 10.0, self.secret, 1.0], np.float32)
        partial = full.copy()
        partial[list(self.hidden)] = 0.0
        return partial, full

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = 0.0
        self.t = 0
        self.secret = float(self.np_random.choice([-1.0, 1.0]))
        partial, full = self._views()
        return partial, {"full_obs": full}

    def step(self, action):
        a = int(action) if self.discrete else float(np.clip(action, -1, 1)[0] > 0)
        reward = float((a == 1) == (self.secret > 0))
        self.pos += float(self.np_random.normal())
        self.t += 1
        partial, full = self._views()
        truncated = self.t >= self.horizon
        return partial, reward, False, truncated, {"full_obs": full}


class Coin(gym.Env):
    """A coin (±1) tossed at reset pays its value every step, whatever the action: the return is
    predictable from the coin alone, which only the full view ``[t/10, coin]`` shows (the
    partial view is ``[t/10, 0]``). A critic that reads the full view can explain the returns;
    one that reads the partial view cannot."""

    metadata = {"render_modes": []}
    horizon = 10

    def __init__(self):
        self.observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(2)

    def _views(self):
        full = np.array([self.t / 10.0, self.coin], np.float32)
        return np.array([self.t / 10.0, 0.0], np.float32), {"full_obs": full}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.coin = 0, float(self.np_random.choice([-1.0, 1.0]))
        return self._views()

    def step(self, action):
        self.t += 1
        partial, info = self._views()
        return partial, self.coin, False, self.t >= self.horizon, info


@pytest.fixture
def toy_env():
    return ToyPOMDP


if "grl-test/Toy-v0" not in gym.registry:
    gym.register("grl-test/Toy-v0", entry_point="tests.conftest:ToyPOMDP")
    gym.register("grl-test/Coin-v0", entry_point="tests.conftest:Coin")
    gym.register(
        "grl-test/ToyBox-v0", entry_point="tests.conftest:ToyPOMDP", kwargs={"discrete": False}
    )


# The longest tests first (seconds measured in session 20 on a 2-core machine with two
# trainings running, `pytest -n 2 --maxschedchunk 1 -m "slow or not slow" --durations=25`:
# COPOS's CartPole check 568, the Ray sweep 163, a sweep with a killed worker 130, the Pendulum
# check 113, the freeze checks 87-96, the kill-and-resume runs 31-94 each, the run locks 26-46;
# the suite 1,219 s, and 610 s in CI). With `--maxschedchunk 1` (Makefile) pytest-xdist hands
# out tests one by one in this order, so a long test never starts last while the other
# process idles.
LONG_FIRST = (
    "tests/test_copos_learning.py::",
    "tests/test_sweep.py::test_ray_backend_matches_local_backend_and_stops_on_sigterm",
    "tests/test_sweep.py::test_sweep_with_a_killed_worker_finishes_on_rerun",
    "tests/test_copos_freeze.py::",
    "tests/test_resume.py::",
    "tests/test_run_lock.py::",
)


def _long_rank(item: pytest.Item) -> int:
    for rank, prefix in enumerate(LONG_FIRST):
        if item.nodeid.startswith(prefix):
            return rank
    return len(LONG_FIRST)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    items.sort(key=_long_rank)  # stable: the rest keep pytest's order
