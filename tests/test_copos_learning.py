"""Slow learning checks of COPOS (docs/copos_reference.md §9 items 15-16), calibrated side by
side against sb3-contrib TRPO with ``benchmarks/calibrate_copos.py`` (numbers in docs/copos.md).

Run with ``pytest -m slow tests/test_copos_learning.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from guided_rl import COPOS

pytestmark = pytest.mark.slow

# Calibrated with benchmarks/calibrate_copos.py (COPOS faithful vs sb3-contrib TRPO, same seeds):
# CartPole 150k: COPOS 496.9 / 500.0 / 492.2 (seeds 0, 1, 2), TRPO 500.0 / 500.0 (seeds 0, 1).
# Those were earlier machines' numbers (to session 17). On sessions 18-19's (the CI's since: it
# printed the same 209.975 for seed 1 at 120k), the same code and seeds give 500.0 / 319.4 /
# 355.2 / 58.0 / 500.0 / 500.0 at 150k (seeds 0-5, benchmarks/calibrate_copos.py): one seed's
# curve is a property of the machine's floating point as much as of COPOS. So the check is the
# reference's own (§9 item 15): 150k steps, seeds 0, 1, 2, at least 2 of the 3 at 300 or more.
# Pendulum (numbers in docs/copos.md, "Results"): with the 'auto' β the entropy is a forced schedule
# (H0 -> -H0 over the run, copos_reference §6) and the KL bound then limits the mean's step to
# ~σ·sqrt(2ε) per iteration, so the return depends on the budget: 150k -1127 / -1020, 300k -717 / -600
# (seeds 0, 1) against TRPO's -280 / -425 (150k) and -175 / -208 (300k). That 300k run is too long for
# CI, so the learning check runs the continuous COPOS step with the entropy constraint off (ω = 0;
# 150k: -244 / -188, better than TRPO), which must learn like TRPO; the 'auto' schedule is checked on a short run here and
# exactly in tests/test_copos.py (copos_reference §9 item 14).
CARTPOLE_STEPS, CARTPOLE_THRESHOLD = 150_000, 300.0
CARTPOLE_SEEDS, CARTPOLE_PASSING = (0, 1, 2), 2  # copos_reference §9 item 15: 2 of 3
PENDULUM_STEPS, PENDULUM_THRESHOLD = 150_000, -600.0  # calibrated: -244 / -188 (seeds 0, 1)
SCHEDULE_STEPS, SCHEDULE_ITERS = 300_000, 10  # budget of copos_reference §9 item 16; 10 iterations


class EntropyRecorder(BaseCallback):
    """Records the entropy after every iteration; stops training after ``max_iters`` of them."""

    def __init__(self, max_iters: int | None = None):
        super().__init__()
        self.entropies: list[float] = []
        self.max_iters = max_iters

    def _on_step(self) -> bool:
        return self.max_iters is None or len(self.entropies) < self.max_iters

    def _on_rollout_start(self) -> None:
        if self.model.last_train_info:
            self.entropies.append(self.model.last_train_info["entropy_after"])

    def _on_training_end(self) -> None:
        if self.max_iters is None:  # else stopped in a rollout: the last iteration is recorded
            self.entropies.append(self.model.last_train_info["entropy_after"])


def _run(
    env_id: str, seed: int, steps: int, n_steps: int, callback=None
) -> tuple[list[float], COPOS]:
    th.set_num_threads(1)
    env = make_vec_env(env_id, n_envs=1, seed=seed)
    model = COPOS("MlpPolicy", env, n_steps=n_steps, seed=seed)
    model.learn(steps, callback=callback)
    return list(env.envs[0].get_episode_rewards()), model


def test_cartpole_discrete_copos_learns():
    """Item 15: n_steps 2048, ε = β = 0.01 (faithful), 150k steps: the last-40 return reaches
    the threshold in 2 of the 3 seeds."""
    last40 = [
        np.mean(_run("CartPole-v1", seed, CARTPOLE_STEPS, 2048)[0][-40:]) for seed in CARTPOLE_SEEDS
    ]
    print("CartPole last-40 per seed:", [round(float(r), 1) for r in last40])
    assert sum(r >= CARTPOLE_THRESHOLD for r in last40) >= CARTPOLE_PASSING, last40


def test_pendulum_continuous_copos_learns():
    """Item 16, adapted: the Gaussian natural-parameter step (entropy constraint off) learns
    Pendulum at 150k (seed 0); see the calibration note above."""
    th.set_num_threads(1)
    env = make_vec_env("Pendulum-v1", n_envs=1, seed=0)
    model = COPOS("MlpPolicy", env, n_steps=2000, seed=0, entropy_bound=None)
    model.learn(PENDULUM_STEPS)
    returns = env.envs[0].get_episode_rewards()
    first, last = np.mean(returns[:40]), np.mean(returns[-40:])
    print(f"Pendulum (entropy off) first40 {first:.1f} last40 {last:.1f}")
    assert last >= PENDULUM_THRESHOLD


def test_pendulum_auto_entropy_schedule():
    """Items 14/16: with 'auto' β (resolved for the 300k budget) the entropy falls linearly, by
    exactly β per iteration; the run is stopped after SCHEDULE_ITERS iterations."""
    rec = EntropyRecorder(max_iters=SCHEDULE_ITERS)
    _, model = _run("Pendulum-v1", 0, SCHEDULE_STEPS, 2000, callback=rec)
    beta = model.resolved_entropy_bound
    assert beta == pytest.approx(
        2 * 0.5 * math.log(2 * math.pi * math.e) / math.ceil(SCHEDULE_STEPS / 2000)
    )
    h = np.array(rec.entropies)
    assert len(h) >= SCHEDULE_ITERS
    expected = h[0] + beta - beta * np.arange(1, len(h) + 1)
    assert np.max(np.abs(h - expected)) < 0.01
