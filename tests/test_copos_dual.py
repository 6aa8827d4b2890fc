"""Unit tests of the COPOS duals and η search (docs/copos_reference.md §9 items 1-5, 9 and the
exact bandit of 11). "item n" below is §9 item n there."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import log_softmax, softmax

from guided_rl.algos.copos.dual import (
    DiscreteDualInputs,
    GaussianDualInputs,
    discrete_dual,
    discrete_pi_star,
    gaussian_dual,
    gaussian_log_partition,
    gaussian_pi_star,
    solve_dual,
)
from guided_rl.algos.copos.search import eta_search

EPS = BETA = 0.01


def _softmax_problem(seed: int = 0, n: int = 50, d: int = 6, n_act: int = 4, scale: float = 1.0):
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(n, d))
    theta = 0.3 * rng.normal(size=(d, n_act))
    w = scale * rng.normal(size=(d, n_act))
    logits = phi @ theta
    logp = log_softmax(logits, axis=1)
    h_old = float(np.mean(-np.sum(np.exp(logp) * logp, axis=1)))
    return phi, theta, w, DiscreteDualInputs(logp_old=logp, F=phi @ w, H_old=h_old)


def _gauss_problem(seed: int = 0, n: int = 40, d: int = 5, n_act: int = 2, scale: float = 1.0):
    rng = np.random.default_rng(seed)
    phi = np.tanh(rng.normal(size=(n, d)))
    p = rng.uniform(0.5, 2.0, size=n_act)
    ktprec = 0.3 * rng.normal(size=(d, n_act))
    w_p = 0.2 * scale * rng.normal(size=n_act)
    W = scale * rng.normal(size=(d, n_act))
    inp = GaussianDualInputs.from_features(phi, np.zeros_like(phi), p, ktprec, w_p, W)
    return phi, p, ktprec, w_p, W, inp


def _cat_kl(logp, logq):
    return float(np.mean(np.sum(np.exp(logp) * (logp - logq), axis=1)))


def _cat_ent(logp):
    return float(np.mean(-np.sum(np.exp(logp) * logp, axis=1)))


def _gauss_kl(m1, p1, m0, p0):
    """KL(N(m1, 1/p1) ‖ N(m0, 1/p0)), mean over states, summed over dimensions."""
    r = p0 / p1
    return float(np.mean(np.sum(0.5 * (r + p0 * (m1 - m0) ** 2 - 1 - np.log(r)), axis=1)))


def _gauss_ent(p):
    return 0.5 * float(np.sum(np.log(2 * np.pi * np.e / p)))


# --------------------------------------------------------------------------- item 1
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_discrete_dual_gradient_matches_finite_differences(seed):
    _, _, _, inp = _softmax_problem(seed)
    rng = np.random.default_rng(100 + seed)
    for _ in range(3):
        eta, omega = rng.uniform(0.2, 3.0), rng.uniform(0.05, 2.0)
        _, grad = discrete_dual(eta, omega, inp, EPS, BETA)
        h = 1e-6
        fd = [
            (
                discrete_dual(eta + h, omega, inp, EPS, BETA)[0]
                - discrete_dual(eta - h, omega, inp, EPS, BETA)[0]
            )
            / (2 * h),
            (
                discrete_dual(eta, omega + h, inp, EPS, BETA)[0]
                - discrete_dual(eta, omega - h, inp, EPS, BETA)[0]
            )
            / (2 * h),
        ]
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gaussian_dual_gradient_matches_finite_differences(seed):
    *_, inp = _gauss_problem(seed)
    rng = np.random.default_rng(200 + seed)
    lo = float(np.max(-inp.w_p / inp.p)) + 0.1
    for _ in range(3):
        eta = max(lo, rng.uniform(0.5, 5.0))
        omega = rng.uniform(-0.3, 1.0) * eta
        _, grad = gaussian_dual(eta, omega, inp, EPS, BETA)
        h = 1e-6
        fd = [
            (
                gaussian_dual(eta + h, omega, inp, EPS, BETA)[0]
                - gaussian_dual(eta - h, omega, inp, EPS, BETA)[0]
            )
            / (2 * h),
            (
                gaussian_dual(eta, omega + h, inp, EPS, BETA)[0]
                - gaussian_dual(eta, omega - h, inp, EPS, BETA)[0]
            )
            / (2 * h),
        ]
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9)


# --------------------------------------------------------------------------- items 2 and 3
@pytest.mark.parametrize("mode", ["faithful", "safe"])
@pytest.mark.parametrize(
    "seed,scale,beta", [(0, 1.0, 0.01), (1, 3.0, 0.01), (2, 1.0, 0.2), (3, 0.3, 0.001)]
)
def test_discrete_constraints_at_optimum(mode, seed, scale, beta):
    phi, theta, w, inp = _softmax_problem(seed, scale=scale)
    sol = solve_dual("discrete", inp, EPS, beta, safe=mode == "safe")
    assert sol.success
    log_star = discrete_pi_star(sol.eta, sol.omega, inp)
    kl, dh = _cat_kl(log_star, inp.logp_old), inp.H_old - _cat_ent(log_star)
    assert kl <= EPS * (1 + 1e-4)
    assert dh <= beta * (1 + 1e-3)
    if sol.eta > 1e-6:
        assert abs(kl - EPS) < 1e-4 * EPS
    if sol.omega > 1e-6:
        assert abs(dh - beta) < 1e-3 * beta
    # item 3: the parametric update reproduces π* for a log-linear model
    theta_new = (sol.eta * theta + w) / (sol.eta + sol.omega)
    np.testing.assert_allclose(softmax(phi @ theta_new, axis=1), np.exp(log_star), atol=1e-8)


@pytest.mark.parametrize("mode", ["faithful", "safe"])
@pytest.mark.parametrize("seed,scale", [(0, 1.0), (1, 2.0), (2, 0.5)])
def test_gaussian_constraints_at_optimum(mode, seed, scale):
    phi, p, ktprec, w_p, W, inp = _gauss_problem(seed, scale=scale)
    sol = solve_dual("gaussian", inp, EPS, BETA, safe=mode == "safe")
    assert sol.success
    mean_star, prec_star = gaussian_pi_star(sol.eta, sol.omega, inp)
    kl = _gauss_kl(mean_star, prec_star, inp.m, p)
    dh = inp.H_old - _gauss_ent(prec_star)
    assert abs(dh - BETA) < 1e-6  # equality: ω may be negative
    assert abs(kl - EPS) < 1e-4 * EPS
    # item 3: natural-parameter update gives π*
    c = sol.eta + sol.omega
    prec_new = (sol.eta * p + w_p) / c
    ktprec_new = (sol.eta * ktprec + W) / c
    np.testing.assert_allclose(prec_new, (sol.eta * p + w_p) / c, rtol=1e-12)
    np.testing.assert_allclose(prec_new, prec_star, rtol=1e-10)
    np.testing.assert_allclose(phi @ (ktprec_new / prec_new), mean_star, rtol=1e-8, atol=1e-10)


def test_negative_omega_occurs_for_gaussian():
    """The continuous entropy constraint is an equality: with a step that would raise the
    entropy, ω goes negative to force the loss of exactly β."""
    rng = np.random.default_rng(5)
    phi = np.tanh(rng.normal(size=(30, 4)))
    p = np.array([1.0, 1.0])
    ktprec = 0.1 * rng.normal(size=(4, 2))
    inp = GaussianDualInputs.from_features(
        phi, np.zeros_like(phi), p, ktprec, np.array([-0.3, -0.3]), 0.5 * rng.normal(size=(4, 2))
    )
    sol = solve_dual("gaussian", inp, EPS, BETA)
    _, prec_star = gaussian_pi_star(sol.eta, sol.omega, inp)
    assert sol.omega < 0
    assert abs(inp.H_old - _gauss_ent(prec_star) - BETA) < 1e-6


# --------------------------------------------------------------------------- item 4
def test_kl_only_step_is_a_natural_gradient_step():
    eps = 1e-3
    _, theta, w, inp = _softmax_problem(7, scale=1.0)
    sol = solve_dual("discrete", inp, eps, None, safe=True)
    assert sol.omega == 0.0
    theta_new = (sol.eta * theta + w) / (sol.eta + sol.omega)
    np.testing.assert_allclose(theta_new, theta + w / sol.eta, rtol=1e-12)
    pi = np.exp(inp.logp_old)
    var = np.sum(pi * inp.F**2, axis=1) - np.sum(pi * inp.F, axis=1) ** 2  # wᵀFw per state
    eta_trpo = math.sqrt(float(np.mean(var)) / (2 * eps))
    assert abs(sol.eta / eta_trpo - 1) < 0.01


# --------------------------------------------------------------------------- item 5
def test_gaussian_dual_against_quadrature_and_stable_form():
    rng = np.random.default_rng(3)
    p = np.array([1.3])
    m = rng.normal(size=(3, 1))
    u = rng.normal(size=(3, 1))
    w_p = np.array([0.2])
    inp = GaussianDualInputs(p=p, m=m, w_p=w_p, u=u, H_old=_gauss_ent(p))
    for eta, omega in [(0.7, 0.3), (2.0, -0.5), (5.0, 1.0)]:
        c = eta + omega
        closed = gaussian_log_partition(eta, omega, inp)
        for s in range(3):

            def integrand(a, s=s, eta=eta, c=c):
                log_old = -0.5 * p[0] * (a - m[s, 0]) ** 2 + 0.5 * math.log(p[0] / (2 * math.pi))
                q = -0.5 * w_p[0] * a**2 + u[s, 0] * a
                return math.exp((eta * log_old + q) / c)

            val, _ = quad(integrand, -np.inf, np.inf, epsabs=0, epsrel=1e-12, limit=200)
            np.testing.assert_allclose(closed[s], c * math.log(val), rtol=1e-8)
    for eta in [1.0, 10.0, 1e3]:
        np.testing.assert_allclose(
            gaussian_log_partition(eta, 0.1, inp, stable=True),
            gaussian_log_partition(eta, 0.1, inp, stable=False),
            rtol=1e-7,
        )
    big = gaussian_log_partition(1e7, 0.1, inp, stable=True)
    assert np.all(np.isfinite(big))
    # at huge η the quadratic term tends to the exact limit u m − ½ w_p m² (per dimension)
    g, grad = gaussian_dual(1e7, 0.1, inp, EPS, BETA)
    assert np.isfinite(g) and np.all(np.isfinite(grad))


# --------------------------------------------------------------------------- item 9
def test_faithful_eta_search_trial_sequence():
    eta0 = 2.0
    tried = []

    def oracle(eta_try):
        tried.append(eta_try / eta0)
        feasible = eta_try >= 0.9 * eta0
        return -eta_try, (0.5 * EPS if feasible else 2 * EPS), eta_try

    res = eta_search(eta0, oracle, EPS)
    expected = [10, 50.5, 25.75, 13.375, 7.1875, 2.942, 0.749, 0.977, 0.287, 0.305]
    np.testing.assert_allclose(tried, expected, rtol=2e-3)
    assert res.accepted
    assert res.eta / eta0 == pytest.approx(0.977, rel=2e-3)
    assert res.best == res.eta


def test_eta_search_rejects_when_nothing_feasible():
    eta0 = 2.0

    def oracle(eta_try):
        return -eta_try, (0.5 * EPS if eta_try >= 20 * eta0 else 2 * EPS), eta_try

    res = eta_search(eta0, oracle, EPS)
    assert res.eta == eta0
    assert not res.accepted and res.best is None
    assert len(res.trials) == 10


def test_eta_search_treats_nan_as_infeasible():
    res = eta_search(1.0, lambda e: (float("nan"), float("nan"), e), EPS)
    assert not res.accepted and res.eta == 1.0


# --------------------------------------------------------------------------- item 11 (exact)
def _bandit(beta, iters=50, safe=False):
    q = np.array([1.0, 0.5, 0.0, 0.0, 0.0])
    theta = np.zeros(5)
    hist = []
    for _ in range(iters):
        logp = log_softmax(theta)[None]
        h_old = _cat_ent(logp)
        # exact compatible Q for a softmax with one state: natural gradient = advantage (+const)
        inp = DiscreteDualInputs(logp_old=logp, F=q[None], H_old=h_old)
        sol = solve_dual("discrete", inp, EPS, beta, safe=safe)
        theta = (sol.eta * theta + q) / (sol.eta + sol.omega)
        logp_new = log_softmax(theta)[None]
        hist.append(
            (
                _cat_kl(logp_new, logp),
                h_old - _cat_ent(logp_new),
                _cat_ent(logp_new),
                float(np.exp(logp_new[0]) @ q),
            )
        )
    return hist


def test_exact_softmax_bandit():
    hist = _bandit(BETA)
    for k, (kl, dh, h, _) in enumerate(hist, start=1):
        assert kl <= EPS * (1 + 1e-3)
        assert dh <= BETA * (1 + 1e-3)
        assert h >= math.log(5) - k * BETA * (1 + 1e-3)
    assert hist[-1][3] == pytest.approx(0.722, abs=0.01)
    assert hist[-1][2] == pytest.approx(math.log(5) - 50 * BETA, abs=1e-3)
    kl_only = _bandit(None, safe=True)
    assert max(x[1] for x in kl_only) > 5 * BETA  # loses entropy much faster
    assert kl_only[-1][2] < hist[-1][2] - 0.5
