"""The faithful-mode collapse of discrete COPOS on a nearly deterministic policy, in miniature.

On RockSample(4,4) (partial, batch 5000, seed 0) faithful COPOS learned the exit policy, then its
entropy jumped around and finally fell to exactly 0 with a degenerate policy (docs/copos.md,
"Results"). The mechanism (docs/copos_reference.md, pitfalls 3-5): once π_old is nearly
deterministic, even a (nearly) greedy π* satisfies the dual's KL(π*‖π_old) ≤ ε (a point mass on
the mode has KL ``−log π_old(mode)``), so the KL multiplier η goes to its 1e-12 floor (and ω too
once H_old < β). Every η-search candidate, η' ≤ 10·η, then has a huge KL(π_old‖π') and is
rejected; the discrete re-solve with η ∈ [η̂ − 1e-3, η̂ + 1e-3] (no floor) returns η = −1e-3; and
the final update ``θ ← (ηθ_old + w_θ)/(η+ω)``, ``β ← β_old + w_β/η`` is applied unconditionally: a
KL of O(1) with an entropy spike (H_old > β), or exploded parameters with entropy exactly 0
(H_old < β), after which g = 0 and COPOS never updates again. Safe mode takes a backtracking
natural-gradient step instead.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from guided_rl import COPOS

EPS = 0.01


class Bandit(gym.Env):
    """One state, 5 arms, r = q[a]; episodes of one step."""

    def __init__(self):
        self.observation_space = spaces.Box(0.0, 2.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Discrete(5)
        self.q = np.array([1.0, 0.5, 0.0, 0.0, 0.0])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.ones(1, dtype=np.float32), {}

    def step(self, action):
        return np.ones(1, dtype=np.float32), float(self.q[int(action)]), True, False, {}


def _one_update(mode: str, p_best: float):
    """One COPOS iteration (batch 2000, hidden layers 8x8) from a policy with π(best) = p_best."""
    m = COPOS(
        "MlpPolicy",
        Bandit(),
        n_steps=2000,
        seed=0,
        mode=mode,
        entropy_bound=0.01,
        target_kl=EPS,
        policy_kwargs=dict(net_arch=[8, 8], obs_filter=False),
    )
    pol = m.policy
    with th.no_grad():
        phi = pol.features_from(pol.preprocess(th.ones(1, 1)))[0]
        logit = math.log(p_best / (1 - p_best) * 4)
        pol.head.theta.zero_()
        pol.head.theta[:, 0] = phi * logit / phi.dot(phi)
    before = pol.get_flat_params().clone()
    m.learn(2000)
    return m.last_train_info, before, pol.get_flat_params().clone()


@pytest.mark.parametrize("p_best", [0.99, 0.999])
def test_faithful_applies_the_exploding_step(p_best):
    info, before, after = _one_update("faithful", p_best)
    first = info["solutions"][0]
    assert first.eta <= 1e-9  # the KL constraint is inactive: η at its floor
    assert info["search_accepted"] == 0.0  # every η' ≤ 10η is infeasible
    assert info["eta"] < 0  # the discrete re-solve without a floor (copos_reference pitfall 5)
    assert info["reverted"] == 0.0  # ... and the final step is applied (copos_reference pitfall 4)
    assert info["kl"] > 10 * EPS
    if p_best == 0.99:  # H_old = 0.07 > β: ω binds, the step is an entropy spike
        assert info["entropy_after"] > info["entropy_before"] + 0.5
    else:  # H_old < β: ω at its floor too, θ explodes, the policy is exactly deterministic
        assert info["entropy_before"] < 0.01
        assert info["entropy_after"] == 0.0
        assert float(after.abs().max()) > 1e6 * float(before.abs().max())


@pytest.mark.parametrize("p_best", [0.99, 0.999])
def test_safe_takes_a_bounded_natural_step_instead(p_best):
    """Safe mode neither applies the exploding step nor reverts (a revert hands the next
    iteration the same policy, hence the same dual corner: the freeze, tests/test_copos_freeze.py);
    it backtracks along the natural gradient, inside the trust region and the entropy bound."""
    info, before, after = _one_update("safe", p_best)
    assert info["solutions"][0].eta <= 1e-9  # the same dual corner
    assert info["search_accepted"] == 0.0
    assert info["step_path"] == "natural"
    assert info["reverted"] == 0.0
    assert not th.equal(after, before)
    assert 0.0 < info["kl"] <= 1.5 * EPS
    assert info["entropy_before"] - info["entropy_after"] <= 0.01 + 1e-12
    assert info["surrogate_gain"] >= 0.0
