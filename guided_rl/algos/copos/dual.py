"""The COPOS dual problems (copos_reference §4), in numpy/scipy float64, with no SB3 dependency.

Given the compatible Q-function ``Q̃_w(s,a) = ∇ log π_old(a|s)ᵀ w``, the trust-region problem

    max_π E_s E_π[Q̃_w]   s.t.  E_s KL(π‖π_old) ≤ ε,   E_s H(π) ≥ H_old − β

has the solution ``π* ∝ π_old^{η/(η+ω)} exp(Q̃_w/(η+ω))`` where (η, ω) minimise the convex dual

    G(η,ω) = η ε + ω (β − H_old) + (η+ω) E_s log ∫ π_old^{η/(η+ω)} exp(Q̃_w/(η+ω)) da     (§4.1)

with gradient ``∂G/∂η = ε − E_s KL(π*‖π_old)`` and ``∂G/∂ω = β − H_old + E_s H(π*)``.

Two closed forms are implemented: softmax (§4.2) and diagonal Gaussian with state-independent
precision in natural parameters (§4.3). :func:`solve_dual` wraps ``scipy.optimize.minimize``
(SLSQP) with the original's settings (§4.4) in ``faithful`` mode, and explicit constraints plus
a success check in ``safe`` mode (copos_reference pitfalls 5, 6).

Section (§n) and pitfall numbers refer to ``docs/copos_reference.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.special import logsumexp

__all__ = [
    "BARRIER",
    "DiscreteDualInputs",
    "DualSolution",
    "GaussianDualInputs",
    "discrete_dual",
    "discrete_pi_star",
    "gaussian_candidate_valid",
    "gaussian_dual",
    "gaussian_log_partition",
    "gaussian_pi_star",
    "solve_dual",
]

LOG_2PI = math.log(2.0 * math.pi)
#: value returned by the original objective at invalid points (§4.4, copos_reference pitfall 6)
BARRIER = 1e6
PREC_RANGE = (1e-12, 1e12)  # valid new precisions (§4.4)
KTPREC_MAX = 1e12


# =============================================================================================
# Discrete (softmax) dual, §4.2
# =============================================================================================
@dataclass
class DiscreteDualInputs:
    """Inputs of the softmax dual, on the full batch at the old parameters (§4.2).

    :param logp_old: ``ℓ[s,a] = log π_old(a|s)``, shape (N, |A|)
    :param F: ``F[s,a]``, the JVP of the logits w.r.t. all policy parameters in direction w, (N, |A|)
    :param H_old: mean entropy of π_old over the batch
    """

    logp_old: np.ndarray
    F: np.ndarray
    H_old: float

    def __post_init__(self) -> None:
        self.logp_old = np.asarray(self.logp_old, dtype=np.float64)
        self.F = np.asarray(self.F, dtype=np.float64)
        self.H_old = float(self.H_old)


def discrete_pi_star(eta: float, omega: float, inp: DiscreteDualInputs) -> np.ndarray:
    """log π*(·|s) = log_softmax(z), z = (η ℓ + F)/(η+ω) (§4.2); shape (N, |A|)."""
    z = (eta * inp.logp_old + inp.F) / (eta + omega)
    return z - logsumexp(z, axis=1, keepdims=True)


def discrete_dual(
    eta: float, omega: float, inp: DiscreteDualInputs, eps: float, beta: float
) -> tuple[float, np.ndarray]:
    """G(η,ω) and its analytic gradient for the softmax policy (§4.2, §4.1 identities)."""
    c = eta + omega
    z = (eta * inp.logp_old + inp.F) / c
    lse = logsumexp(z, axis=1)
    g = eta * eps + omega * (beta - inp.H_old) + c * float(np.mean(lse))
    log_pi = z - lse[:, None]
    pi = np.exp(log_pi)
    kl = float(np.mean(np.sum(pi * (log_pi - inp.logp_old), axis=1)))  # E_s KL(π*‖π_old)
    ent = float(np.mean(-np.sum(pi * log_pi, axis=1)))  # E_s H(π*)
    return g, np.array([eps - kl, beta - inp.H_old + ent])


# =============================================================================================
# Gaussian dual, §4.3
# =============================================================================================
@dataclass
class GaussianDualInputs:
    """Inputs of the Gaussian dual (diagonal, constant precision), full batch at old parameters.

    :param p: old precision, shape (A,)
    :param m: old means ``m_s = φ_s K``, shape (N, A)
    :param w_p: precision part of w_θ, shape (A,)
    :param u: ``u_s = φ_s W + f_s · ktprec`` (W the ktprec part of w_θ, f_s the feature JVP), (N, A)
    :param H_old: entropy of π_old (state independent)
    :param ktprec: old ktprec (d, A), only for the candidate validity check (optional)
    :param W: ktprec part of w_θ (d, A), only for the candidate validity check (optional)
    """

    p: np.ndarray
    m: np.ndarray
    w_p: np.ndarray
    u: np.ndarray
    H_old: float
    ktprec: np.ndarray | None = None
    W: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.p = np.asarray(self.p, dtype=np.float64).reshape(-1)
        self.m = np.asarray(self.m, dtype=np.float64)
        self.w_p = np.asarray(self.w_p, dtype=np.float64).reshape(-1)
        self.u = np.asarray(self.u, dtype=np.float64)
        self.H_old = float(self.H_old)
        if self.ktprec is not None:
            self.ktprec = np.asarray(self.ktprec, dtype=np.float64)
            self.W = np.asarray(self.W, dtype=np.float64)

    @classmethod
    def from_features(
        cls,
        phi: np.ndarray,
        f: np.ndarray,
        p: np.ndarray,
        ktprec: np.ndarray,
        w_p: np.ndarray,
        W: np.ndarray,
    ) -> GaussianDualInputs:
        """Build the inputs from features φ (N, d), feature JVP f (N, d), the old (p, ktprec) and
        w_θ = (w_p, W) (§4.3): m = φ (ktprec/p), u = φ W + f ktprec ("Wsa" and "wa")."""
        phi, f = np.asarray(phi, np.float64), np.asarray(f, np.float64)
        p, ktprec = np.asarray(p, np.float64), np.asarray(ktprec, np.float64)
        W = np.asarray(W, np.float64)
        m = phi @ (ktprec / p)
        u = phi @ W + f @ ktprec
        h_old = 0.5 * float(np.sum(LOG_2PI + 1.0 - np.log(p)))
        return cls(p=p, m=m, w_p=w_p, u=u, H_old=h_old, ktprec=ktprec, W=W)


def gaussian_candidate_valid(eta: float, omega: float, inp: GaussianDualInputs) -> bool:
    """Whether θ = (ηθ_old + w_θ)/(η+ω) is a valid Gaussian (§4.4): η+ω > 0, every new precision
    in (1e-12, 1e12) and every |new ktprec| ≤ 1e12."""
    c = eta + omega
    if not np.isfinite(c) or c <= 0:
        return False
    prec_new = (eta * inp.p + inp.w_p) / c
    if not np.all((prec_new > PREC_RANGE[0]) & (prec_new < PREC_RANGE[1])):
        return False
    return not (
        inp.ktprec is not None
        and inp.W is not None
        and not np.all(np.abs((eta * inp.ktprec + inp.W) / c) <= KTPREC_MAX)
    )


def gaussian_pi_star(
    eta: float, omega: float, inp: GaussianDualInputs
) -> tuple[np.ndarray, np.ndarray]:
    """π*(·|s) = N(h_s/Λ, precision Λ/(η+ω)) (§4.3); returns (mean (N, A), precision (A,))."""
    lam = eta * inp.p + inp.w_p  # Λ ("Haa")
    h = eta * inp.p * inp.m + inp.u  # h_s ("ha")
    return h / lam, lam / (eta + omega)


def gaussian_log_partition(
    eta: float, omega: float, inp: GaussianDualInputs, stable: bool = True
) -> np.ndarray:
    """Per-state ``(η+ω) log ∫ π_old^{η/(η+ω)} exp(Q̃_w/(η+ω)) da`` in closed form (§4.3), (N,).

    ``stable=True`` uses ``½(2ηpmu + u² − ηp w_p m²)/Λ`` for the quadratic term (algebraically
    equal to ``½(h²/Λ − ηpm²)``, which cancels catastrophically for large η)."""
    c = eta + omega
    lam = eta * inp.p + inp.w_p  # Λ ("Haa")
    if stable:
        quad = (
            0.5
            * (2.0 * eta * inp.p * inp.m * inp.u + inp.u**2 - eta * inp.p * inp.w_p * inp.m**2)
            / lam
        )
    else:
        h = eta * inp.p * inp.m + inp.u  # h_s ("ha")
        quad = 0.5 * (h**2 / lam - eta * inp.p * inp.m**2)
    const = (
        -0.5 * eta * float(np.sum(np.log(2.0 * np.pi / inp.p)))  # normaliser of π_old^η
        + 0.5 * c * float(np.sum(np.log(2.0 * np.pi * c / lam)))  # after completing the square
    )
    return const + np.sum(quad, axis=1)


def gaussian_dual(
    eta: float,
    omega: float,
    inp: GaussianDualInputs,
    eps: float,
    beta: float,
    stable: bool = True,
) -> tuple[float, np.ndarray]:
    """G(η,ω) and its analytic gradient for the Gaussian policy (§4.3, §4.1 identities)."""
    c = eta + omega
    lam = eta * inp.p + inp.w_p
    g = (
        eta * eps
        - omega * (inp.H_old - beta)
        + float(np.mean(gaussian_log_partition(eta, omega, inp, stable)))
    )
    # Gradient by the §4.1 identities
    mean_star, prec_star = gaussian_pi_star(eta, omega, inp)
    ratio = inp.p / prec_star  # σ*² / σ_old²
    kl = 0.5 * (ratio + inp.p * (mean_star - inp.m) ** 2 - 1.0 - np.log(ratio))
    kl_mean = float(np.mean(np.sum(kl, axis=1)))  # E_s KL(π*‖π_old)
    ent = 0.5 * float(np.sum(LOG_2PI + 1.0 + np.log(c / lam)))  # H(π*)
    return g, np.array([eps - kl_mean, beta - inp.H_old + ent])


# =============================================================================================
# Solver, §4.4
# =============================================================================================
@dataclass
class DualSolution:
    """Result of :func:`solve_dual`."""

    eta: float
    omega: float
    success: bool
    fun: float
    message: str = ""
    nit: int = 0
    info: dict[str, Any] = field(default_factory=dict)


def _is_valid(kind: str, eta: float, omega: float, inp: Any, eta_zero_invalid: bool = True) -> bool:
    if not (np.isfinite(eta) and np.isfinite(omega)):
        return False
    if kind == "discrete":
        # the original: η+ω < 0 or η = 0 is invalid
        return not (eta + omega < 0 or (eta_zero_invalid and eta == 0) or eta + omega == 0)
    return gaussian_candidate_valid(eta, omega, inp)


def solve_dual(
    kind: str,
    inp: DiscreteDualInputs | GaussianDualInputs,
    eps: float,
    beta: float | None,
    x0: tuple[float, float] | None = None,
    eta_bounds: tuple[float, float | None] = (1e-12, None),
    omega_lower: float | None = None,
    ftol: float = 1e-12,
    safe: bool = False,
    maxiter: int = 100,
) -> DualSolution:
    """
    Minimise the dual with SLSQP (§4.4).

    :param kind: ``"discrete"`` or ``"gaussian"``
    :param inp: the dual inputs
    :param eps: KL bound ε
    :param beta: entropy bound β; ``None`` switches the entropy constraint off (ω = 0;
        copos_reference pitfall 15)
    :param x0: start point, default (1, 0.5) discrete / (0.5, 2.0) Gaussian
    :param eta_bounds: bounds of η; ``(η̂−1e-3, η̂+1e-3)`` for the re-solve with η pinned
    :param omega_lower: lower bound of ω, default 1e-12 (discrete, an inequality) or −100
        (Gaussian, which makes the entropy constraint an equality, §6)
    :param ftol: SLSQP ftol (1e-12 first solve, 1e-16 re-solve)
    :param safe: explicit linear constraints instead of the barrier (copos_reference pitfall 6)
        and a success check; in faithful mode ``success`` is only reported, never acted upon
    :param maxiter: SLSQP iteration limit
    :return: the solution, with the original's post-fixes applied
    """
    if kind not in ("discrete", "gaussian"):
        raise ValueError(f"kind must be 'discrete' or 'gaussian', got {kind!r}")
    gaussian = kind == "gaussian"
    dual_fn = gaussian_dual if gaussian else discrete_dual
    entropy_off = beta is None
    beta_val = 0.0 if beta is None else float(beta)
    if x0 is None:
        x0 = (0.5, 2.0) if gaussian else (1.0, 0.5)
    if omega_lower is None:
        omega_lower = -100.0 if gaussian else 1e-12
    eta0, omega0 = float(x0[0]), float(x0[1])
    # The Gaussian dual with β off uses η alone, also in its log-det term (§4.4);
    # the discrete one optimises ω jointly and zeroes it afterwards (a quirk kept in faithful mode).
    fix_omega = entropy_off and (gaussian or safe)
    if fix_omega:
        omega0 = 0.0
    # Gaussian start point: double η₀ until the start is valid (§4.4)
    if gaussian:
        for _ in range(200):
            if _is_valid(kind, eta0, omega0, inp):
                break
            eta0 *= 2.0
    lo, hi = eta_bounds
    if safe and lo is not None:
        lo = max(lo, 1e-12)  # copos_reference pitfall 5
    eta0 = min(max(eta0, lo if lo is not None else eta0), hi if hi is not None else eta0)

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        eta, omega = float(x[0]), 0.0 if fix_omega else float(x[1])
        if not _is_valid(kind, eta, omega, inp):
            val, grad = BARRIER, np.zeros(2)  # the original's discontinuous barrier
        else:
            with np.errstate(all="ignore"):
                val, grad = dual_fn(eta, omega, inp, eps, beta_val)  # type: ignore[arg-type]
            if not (np.isfinite(val) and np.all(np.isfinite(grad))):
                val, grad = BARRIER, np.zeros(2)
        return val, (grad[:1] if fix_omega else grad)

    constraints: list[dict[str, Any]] = []
    if safe:
        # Explicit linear constraints (copos_reference pitfall 6): η + ω > 0 and, for the Gaussian,
        # 1e-12 (η+ω) < Λ_i = η p_i + w_p,i < 1e12 (η+ω), which implies Λ ≻ 0.
        margin = 1e-10
        if not fix_omega:
            constraints.append(
                {
                    "type": "ineq",
                    "fun": lambda x: np.array([x[0] + x[1] - margin]),
                    "jac": lambda x: np.array([[1.0, 1.0]]),
                }
            )
        if gaussian:
            g_inp: GaussianDualInputs = inp  # type: ignore[assignment]
            p, wp = g_inp.p, g_inp.w_p
            n = p.size

            def lam_lo(x: np.ndarray) -> np.ndarray:
                om = 0.0 if fix_omega else x[1]
                return x[0] * p + wp - 1e-9 * (x[0] + om) - margin

            def lam_hi(x: np.ndarray) -> np.ndarray:
                om = 0.0 if fix_omega else x[1]
                return 1e11 * (x[0] + om) - (x[0] * p + wp)

            # Both constraints are linear in (eta, omega): constant Jacobians.
            if fix_omega:
                jac_lo_value = (p - 1e-9).reshape(n, 1)
                jac_hi_value = (1e11 - p).reshape(n, 1)
            else:
                jac_lo_value = np.stack([p - 1e-9, np.full(n, -1e-9)], axis=1)
                jac_hi_value = np.stack([1e11 - p, np.full(n, 1e11)], axis=1)

            def jac_lo(x: np.ndarray, value: np.ndarray = jac_lo_value) -> np.ndarray:
                return value

            def jac_hi(x: np.ndarray, value: np.ndarray = jac_hi_value) -> np.ndarray:
                return value

            constraints += [
                {"type": "ineq", "fun": lam_lo, "jac": jac_lo},
                {"type": "ineq", "fun": lam_hi, "jac": jac_hi},
            ]

    bounds = [(lo, hi)] if fix_omega else [(lo, hi), (omega_lower, None)]
    start = np.array([eta0] if fix_omega else [eta0, omega0])
    res = minimize(
        objective,
        start,
        method="SLSQP",
        jac=True,
        bounds=bounds,
        constraints=constraints,
        options={"ftol": ftol, "maxiter": maxiter},
    )
    eta = float(res.x[0])
    omega = 0.0 if fix_omega else float(res.x[1])
    valid = _is_valid(kind, eta, omega, inp)
    success = bool(res.success) and np.isfinite(res.fun) and res.fun < BARRIER and valid
    # Post-fixes of the original (§4.4)
    if gaussian and eta + omega <= 0:
        omega = 1e-6 - eta
    if entropy_off:
        omega = 0.0
    return DualSolution(
        eta=eta,
        omega=omega,
        success=success,
        fun=float(res.fun),
        message=str(res.message),
        nit=int(getattr(res, "nit", 0)),
        info={"x0": (eta0, omega0), "valid": valid},
    )
