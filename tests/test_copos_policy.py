"""Unit tests of CompatiblePolicy: JVPs, FVP, split/order, filter (docs/copos_reference.md §9
items 6-8; "item n" below is §9 item n there)."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from guided_rl.algos.copos.copos import make_fvp
from guided_rl.algos.copos.policies import CompatiblePolicy
from guided_rl.algos.copos.search import conjugate_gradient


def _policy(action_space, hidden=(4, 4), obs_dim=3, seed=0, **kwargs):
    th.manual_seed(seed)
    obs_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
    pol = CompatiblePolicy(obs_space, action_space, lambda _: 1e-3, net_arch=list(hidden), **kwargs)
    return pol.double()


DISC = spaces.Discrete(3)
CONT = spaces.Box(-1, 1, shape=(2,), dtype=np.float32)


def test_default_architecture_and_init():
    pol = CompatiblePolicy(spaces.Box(-1, 1, (5,)), CONT, lambda _: 1e-3)
    assert pol.net_arch == {"pi": [32, 32], "vf": [32, 32]}
    lin = [m for m in pol.pi_features if isinstance(m, th.nn.Linear)]
    assert [m.out_features for m in lin] == [32, 32]
    assert all(
        isinstance(m, th.nn.Tanh) for m in pol.pi_features if not isinstance(m, th.nn.Linear)
    )
    for m in lin:
        # normc(1.0)
        np.testing.assert_allclose(m.weight.norm(dim=1).detach().numpy(), 1.0, rtol=1e-5)
        assert float(m.bias.detach().abs().max()) == 0.0
    np.testing.assert_allclose(pol.head.prec.detach().numpy(), 1.0)
    np.testing.assert_allclose(pol.head.ktprec.detach().numpy(), 0.5 / 32)
    # the optimizer covers the value parameters only (copos_reference pitfall 14)
    opt_params = {id(p) for g in pol.optimizer.param_groups for p in g["params"]}
    assert opt_params == {id(p) for p in pol.value_params()}
    assert pol.optimizer.defaults["eps"] == 1e-8
    disc = CompatiblePolicy(spaces.Box(-1, 1, (5,)), DISC, lambda _: 1e-3)
    assert disc.head.theta.shape == (32, 3) and float(disc.head.theta.detach().abs().max()) <= 0.1


@pytest.mark.parametrize("space", [spaces.MultiDiscrete([2, 2]), spaces.MultiBinary(3)])
def test_rejects_other_action_spaces(space):
    with pytest.raises(ValueError, match=type(space).__name__):
        CompatiblePolicy(spaces.Box(-1, 1, (3,)), space, lambda _: 1e-3)


def test_rejects_sde():
    with pytest.raises(ValueError, match="gSDE"):
        CompatiblePolicy(spaces.Box(-1, 1, (3,)), CONT, lambda _: 1e-3, use_sde=True)


# --------------------------------------------------------------------------- item 8
@pytest.mark.parametrize("space", [DISC, CONT])
def test_split_and_flat_order(space):
    pol = _policy(space)
    n = pol.n_beta + pol.n_theta
    w = th.arange(n, dtype=th.float64)
    _, w_theta = pol.split(w)
    assert w_theta.numel() == pol.n_theta
    np.testing.assert_array_equal(w_theta.numpy(), np.arange(n - pol.n_theta, n))
    parts = pol.split_theta(w_theta)
    if space is DISC:
        assert parts[0].shape == pol.head.theta.shape
    else:
        w_p, w_k = parts
        np.testing.assert_array_equal(w_p.numpy(), np.arange(n - pol.n_theta, n - pol.n_theta + 2))
        assert w_k.shape == pol.head.ktprec.shape
    old = pol.get_flat_params()
    pol.set_flat_params(w)
    assert th.equal(pol.get_flat_params(), w)
    if space is DISC:
        assert th.equal(pol.head.theta.detach().reshape(-1), w_theta)
    else:
        assert th.equal(pol.head.prec.detach(), w_theta[:2])
    pol.set_flat_params(old)
    assert th.equal(pol.get_flat_params(), old)


# --------------------------------------------------------------------------- item 6
def test_logits_jvp_matches_finite_differences():
    pol = _policy(DISC)
    x = th.randn(7, 3, dtype=th.float64)
    w = th.randn(pol.n_beta + pol.n_theta, dtype=th.float64)
    _, jv = pol.logits_jvp(x, w)
    flat = pol.get_flat_params()
    h = 1e-6

    def logits(f):
        return pol.dist_params_from(x, pol.unflatten(f))[0]

    fd = (logits(flat + h * w) - logits(flat - h * w)) / (2 * h)
    np.testing.assert_allclose(jv.numpy(), fd.detach().numpy(), rtol=1e-6, atol=1e-8)


def test_features_jvp_matches_finite_differences():
    pol = _policy(CONT)
    x = th.randn(7, 3, dtype=th.float64)
    w_beta = th.randn(pol.n_beta, dtype=th.float64)
    phi, jv = pol.features_jvp(x, w_beta)
    beta = th.cat([p.detach().reshape(-1) for p in pol.beta_params()])
    h = 1e-6

    def feats(b):
        chunks, start = [], 0
        for p in pol.beta_params():
            chunks.append(b[start : start + p.numel()].view_as(p))
            start += p.numel()
        return pol.features_from(x, chunks)

    fd = (feats(beta + h * w_beta) - feats(beta - h * w_beta)) / (2 * h)
    np.testing.assert_allclose(jv.numpy(), fd.detach().numpy(), rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(phi.detach().numpy(), pol.features_from(x).detach().numpy())


# --------------------------------------------------------------------------- item 7
def _explicit_fisher(pol, x):
    params = pol.policy_params()
    flat = pol.get_flat_params()
    old = tuple(t.detach() for t in pol.dist_params_from(x))
    if pol.discrete:
        # F = E_s Σ_a π ∇logπ ∇logπᵀ
        def logp_fn(f):
            return th.log_softmax(pol.dist_params_from(x, pol.unflatten(f))[0], dim=-1)

        jac = th.autograd.functional.jacobian(logp_fn, flat)  # (N, A, P)
        pi = th.softmax(old[0], dim=-1)
        return th.einsum("na,nap,naq->pq", pi, jac, jac) / x.shape[0]

    def kl_fn(f):
        return pol.kl_from(old, pol.dist_params_from(x, pol.unflatten(f))).mean()

    del params
    return th.autograd.functional.hessian(kl_fn, flat)


@pytest.mark.parametrize("space", [DISC, CONT])
def test_fvp_matches_explicit_fisher_and_cg_solves(space):
    pol = _policy(space)
    x = th.randn(20, 3, dtype=th.float64)
    old = tuple(t.detach() for t in pol.dist_params_from(x))
    fvp = make_fvp(pol, x, old, damping=0.1)
    fisher = _explicit_fisher(pol, x)
    n = fisher.shape[0]
    damped = fisher + 0.1 * th.eye(n, dtype=th.float64)
    v = th.randn(n, dtype=th.float64)
    np.testing.assert_allclose(fvp(v).detach().numpy(), (damped @ v).numpy(), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(
        fvp(v, damping=False).detach().numpy(), (fisher @ v).numpy(), rtol=1e-8, atol=1e-10
    )
    g = th.randn(n, dtype=th.float64)
    w = conjugate_gradient(lambda u: fvp(u).detach(), g, max_iter=500, residual_tol=1e-24)
    np.testing.assert_allclose(w.numpy(), th.linalg.solve(damped, g).numpy(), rtol=1e-6, atol=1e-8)


def test_cg_is_deterministic_and_zero_start():
    a = th.tensor([[3.0, 1.0], [1.0, 2.0]], dtype=th.float64)
    b = th.tensor([1.0, 1.0], dtype=th.float64)
    x1 = conjugate_gradient(lambda v: a @ v, b, max_iter=1)
    # one CG step from zero is the steepest-descent step along b
    alpha = (b @ b) / (b @ a @ b)
    np.testing.assert_allclose(x1.numpy(), (alpha * b).numpy())
    np.testing.assert_allclose(
        conjugate_gradient(lambda v: a @ v, b, max_iter=2).numpy(), th.linalg.solve(a, b).numpy()
    )


# --------------------------------------------------------------------------- distribution
def test_gaussian_distribution_in_natural_parameters():
    pol = _policy(CONT)
    with th.no_grad():
        pol.head.prec.copy_(th.tensor([4.0, 0.25], dtype=th.float64))
    x = th.randn(5, 3, dtype=th.float64)
    mean, prec = pol.dist_params_from(x)
    phi = pol.features_from(x)
    np.testing.assert_allclose(
        mean.detach().numpy(), (phi @ (pol.head.ktprec / pol.head.prec)).detach().numpy()
    )
    dist = pol._distribution_from_params((mean, prec))
    np.testing.assert_allclose(dist.distribution.stddev[0].detach().numpy(), [0.5, 2.0])
    a = th.randn(5, 2, dtype=th.float64)
    np.testing.assert_allclose(
        pol.log_prob_from((mean, prec), a).detach().numpy(), dist.log_prob(a).detach().numpy()
    )
    # KL summed over action dimensions (copos_reference §0.7)
    kl = pol.kl_from((mean, prec), (mean + 1.0, prec))
    np.testing.assert_allclose(kl.detach().numpy(), 0.5 * (4.0 + 0.25), rtol=1e-10)
    assert pol.entropy_const() == pytest.approx(float(dist.entropy()[0]), rel=1e-10)


def test_obs_filter_updates_and_clips():
    pol = _policy(CONT, obs_dim=2)
    raw = th.tensor([[1.0, 100.0], [3.0, 100.0], [5.0, 100.0]], dtype=th.float64)
    pol.update_obs_filter(raw)
    count = 3 + 1e-2
    mean = raw.sum(0) / count
    std = th.sqrt(th.clamp((1e-2 + (raw**2).sum(0)) / count - mean**2, min=1e-2))
    np.testing.assert_allclose(pol.obs_mean.numpy(), mean.numpy())
    np.testing.assert_allclose(pol.obs_std.numpy(), std.numpy())
    x = pol.preprocess(th.tensor([[1e6, 100.0]]))
    assert float(x[0, 0]) == 5.0  # clipped to ±5
    assert "obs_sum" in pol.state_dict() and "obs_count" in pol.state_dict()


def test_discrete_observations_are_one_hot_and_unfiltered():
    pol = CompatiblePolicy(spaces.Discrete(4), DISC, lambda _: 1e-3)
    assert not pol.use_filter
    x = pol.preprocess(th.tensor([2]))
    np.testing.assert_array_equal(x.numpy(), [[0, 0, 1, 0]])
