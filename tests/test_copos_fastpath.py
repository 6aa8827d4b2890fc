"""The lean rollout path of ``CompatiblePolicy`` gives bit-identical results to the reference
computation (per-call parameter iteration, ``functional_call``, uncached filter statistics and
SB3's validating ``proba_distribution``), both per call and for a whole seeded ``learn()``."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from torch.func import functional_call

from guided_rl import COPOS
from guided_rl.algos.copos import CompatiblePolicy


class ReferencePolicy(CompatiblePolicy):
    """The pre-optimisation computation, kept as the oracle of the fast path."""

    def beta_params(self):
        return list(self.pi_features.parameters())

    def theta_params(self):
        return [self.head.theta] if self.discrete else [self.head.prec, self.head.ktprec]

    def preprocess(self, obs):
        from stable_baselines3.common.preprocessing import preprocess_obs

        x = preprocess_obs(obs, self.observation_space)
        x = x.reshape(x.shape[0], -1)
        dtype = self.head.prec.dtype if not self.discrete else self.head.theta.dtype
        if self.use_filter:
            x = (x.double() - self.obs_mean) / self.obs_std
            x = th.clamp(x, -self.clip_obs, self.clip_obs)
        return x.to(dtype)

    def features_from(self, x, beta=None):
        if beta is None:
            return self.pi_features(x)
        names = [name for name, _ in self.pi_features.named_parameters()]
        return functional_call(self.pi_features, dict(zip(names, beta, strict=True)), (x,))

    def dist_params_from(self, x, params=None):
        if params is None:
            params = list(self.policy_params())
        n_beta = len(self.beta_params())
        phi = self.features_from(x, params[:n_beta] if n_beta else None)
        if self.discrete:
            return (phi @ params[n_beta],)
        prec, ktprec = params[n_beta], params[n_beta + 1]
        return phi @ (ktprec / prec), prec

    def _distribution_from_params(self, dist_params):
        if self.discrete:
            return self.action_dist.proba_distribution(action_logits=dist_params[0])
        mean, prec = dist_params
        return self.action_dist.proba_distribution(mean, -0.5 * th.log(prec))


def _pair(obs_space, act_space):
    lr = lambda _: 1e-3  # noqa: E731
    th.manual_seed(0)
    fast = CompatiblePolicy(obs_space, act_space, lr)
    th.manual_seed(0)
    ref = ReferencePolicy(obs_space, act_space, lr)
    ref.load_state_dict(fast.state_dict())
    return fast, ref


def _same_forward(fast, ref, obs, deterministic=False):
    th.manual_seed(123)
    a1, v1, l1 = fast(obs, deterministic=deterministic)
    th.manual_seed(123)
    a2, v2, l2 = ref(obs, deterministic=deterministic)
    for x, y in ((a1, a2), (v1, v2), (l1, l2)):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert th.equal(x, y)


SPACES = [
    (spaces.Box(-3, 3, (4,), np.float32), spaces.Box(-2, 2, (2,), np.float32)),
    (spaces.Box(-3, 3, (4,), np.float32), spaces.Discrete(3)),
    (spaces.Discrete(5), spaces.Discrete(4)),
]


@pytest.mark.parametrize("obs_space,act_space", SPACES)
def test_forward_bit_identical(obs_space, act_space):
    fast, ref = _pair(obs_space, act_space)
    obs_np = np.stack([obs_space.sample() for _ in range(7)])
    obs = th.as_tensor(obs_np)
    with th.no_grad():
        for batch in (obs[:1], obs):  # one-observation rollout calls and a batch
            _same_forward(fast, ref, batch)
            _same_forward(fast, ref, batch, deterministic=True)
    # the filter changes (cache keyed on the buffers' versions) and so do the parameters
    raw = th.as_tensor(np.stack([obs_space.sample() for _ in range(50)]))
    fast.update_obs_filter(raw)
    ref.update_obs_filter(raw)
    flat = fast.get_flat_params() + 0.05 * th.randn(fast.get_flat_params().shape)
    fast.set_flat_params(flat)
    ref.set_flat_params(flat)
    with th.no_grad():
        _same_forward(fast, ref, obs[:1])
        _same_forward(fast, ref, obs)
    # evaluate_actions / predict_values / get_distribution agree as well
    actions = fast(obs)[0]
    for x, y in zip(
        fast.evaluate_actions(obs, actions), ref.evaluate_actions(obs, actions), strict=True
    ):
        assert th.equal(x, y)
    assert th.equal(fast.predict_values(obs), ref.predict_values(obs))
    # load_state_dict (filter and parameters copied in place) invalidates nothing stale
    other, _ = _pair(obs_space, act_space)
    other.load_state_dict(fast.state_dict())
    with th.no_grad():
        _same_forward(other, ref, obs)


def test_caches_follow_dtype_and_state():
    obs_space, act_space = SPACES[0]
    fast, ref = _pair(obs_space, act_space)
    obs = th.as_tensor(np.stack([obs_space.sample() for _ in range(5)]))
    fast.double()
    ref.double()
    with th.no_grad():
        _same_forward(fast, ref, obs)
        assert fast(obs)[2].dtype == th.float64
    before = fast.preprocess(obs).clone()
    fast.update_obs_filter(obs * 3.0)
    assert not th.equal(before, fast.preprocess(obs))
    assert fast.policy_params() == fast.beta_params() + fast.theta_params()
    assert all(
        a is b
        for a, b in zip(
            fast.policy_params(),
            list(fast.pi_features.parameters()) + fast.theta_params(),
            strict=True,
        )
    )


@pytest.mark.parametrize("env_id,mode", [("Pendulum-v1", "faithful"), ("CartPole-v1", "safe")])
def test_learn_bit_identical_to_reference(env_id, mode):
    """A seeded ``learn()`` with the fast policy equals one with the reference policy."""
    th.set_num_threads(1)
    results = []
    for policy in (CompatiblePolicy, ReferencePolicy):
        env = make_vec_env(env_id, n_envs=1, seed=3)
        model = COPOS(policy, env, n_steps=256, seed=3, mode=mode)
        model.learn(3 * 256)
        buf = model.rollout_buffer
        results.append(
            (
                th.cat([p.detach().reshape(-1) for p in model.policy.parameters()]),
                [b.clone() for b in model.policy.buffers()],
                buf.actions.copy(),
                buf.log_probs.copy(),
                buf.values.copy(),
                model.last_train_info["eta"],
                model.last_train_info["kl"],
            )
        )
    (p1, b1, *r1), (p2, b2, *r2) = results
    assert th.equal(p1, p2)
    assert all(th.equal(x, y) for x, y in zip(b1, b2, strict=True))
    for x, y in zip(r1[:3], r2[:3], strict=True):
        assert np.array_equal(x, y)
    assert r1[3:] == r2[3:]
