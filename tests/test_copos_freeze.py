"""Safe-mode COPOS never freezes (issue 8, docs/copos.md "Safe mode").

Before the backtracking natural-gradient path, safe mode reverted every iteration whose dual sat
at its η floor: the policy stayed bit-identical, the next batch was drawn from the same policy,
and the dual landed in the same corner again. On the 5-arm bandit below that froze the policy
at p(best arm) = 0.990 from iteration 150 on (150 of 150 iterations bit-identical).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback

from guided_rl import COPOS

EPS = 0.01
BETA = 0.05
ITERATIONS = 300
N_STEPS = 200


class NoisyBandit(gym.Env):
    """One observation, 5 arms with mean rewards 0, 0.2, 0.4, 0.6, 1.0 and N(0, 0.1) noise."""

    means = np.array([0.0, 0.2, 0.4, 0.6, 1.0])

    def __init__(self):
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Discrete(5)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.ones(1, dtype=np.float32), {}

    def step(self, action):
        reward = float(self.means[int(action)] + self.np_random.normal(0.0, 0.1))
        return np.ones(1, dtype=np.float32), reward, True, False, {}


class IterationRecorder(BaseCallback):
    """Per iteration: the diagnostics of the update and the policy parameters after it."""

    def __init__(self):
        super().__init__()
        self.infos: list[dict] = []
        self.params: list[th.Tensor] = []

    def _on_step(self) -> bool:
        return True

    def _record(self) -> None:
        if self.model.last_train_info:
            self.infos.append(dict(self.model.last_train_info))
            self.params.append(self.model.policy.get_flat_params().clone())

    def _on_rollout_start(self) -> None:
        self._record()

    def _on_training_end(self) -> None:
        self._record()


def _p_best(model: COPOS) -> float:
    obs = th.ones(1, 1)
    with th.no_grad():
        dist = model.policy.get_distribution(obs)
    return float(dist.distribution.probs[0, -1])


@pytest.fixture(scope="module")
def safe_bandit_run():
    env = NoisyBandit()
    env.reset(seed=0)
    model = COPOS(
        "MlpPolicy", env, n_steps=N_STEPS, seed=0, mode="safe", entropy_bound=BETA, target_kl=EPS
    )
    recorder = IterationRecorder()
    model.learn(ITERATIONS * N_STEPS, callback=recorder)
    return model, recorder


def test_safe_mode_keeps_moving_in_the_second_half(safe_bandit_run):
    """At most 10% of the second half's iterations leave the policy bit-identical although the
    batch carried a gradient. Iterations with g = 0 exactly (every sample of the batch is the same
    arm, so the standardised advantages cancel) move no policy-gradient method; the original
    skips them too ("Got zero gradient. not updating")."""
    _, rec = safe_bandit_run
    assert len(rec.infos) == ITERATIONS
    half = ITERATIONS // 2
    frozen = [
        i
        for i in range(half, ITERATIONS)
        if th.equal(rec.params[i], rec.params[i - 1]) and rec.infos[i]["step_path"] != "skipped"
    ]
    assert len(frozen) <= 0.1 * (ITERATIONS - half), f"bit-identical iterations {frozen}"
    reverted = [i for i, info in enumerate(rec.infos) if info["step_path"] == "reverted"]
    assert len(reverted) <= 0.1 * ITERATIONS, reverted


def test_every_applied_step_respects_the_trust_region(safe_bandit_run):
    _, rec = safe_bandit_run
    for i, info in enumerate(rec.infos):
        assert info["kl"] <= 1.5 * EPS, (i, info["step_path"], info["kl"])
        if info["step_path"] == "natural":
            assert info["entropy_before"] - info["entropy_after"] <= BETA + 1e-12, i
        if info["step_path"] == "reverted":
            assert th.equal(rec.params[i], rec.params[i - 1])


def test_the_natural_path_is_what_unfreezes_it(safe_bandit_run):
    model, rec = safe_bandit_run
    paths = [info["step_path"] for info in rec.infos]
    assert paths.count("natural") > 0  # the path is exercised on this bandit
    assert _p_best(model) > 0.999  # the old safe mode froze at entropy 0.045 (p ≈ 0.99)
