"""Small numerical helpers of COPOS: the faithful η search (§5) and a zero-start conjugate
gradient solver (§3 step 7, copos_reference pitfall 11). No SB3 dependency.

Section (§n) and pitfall numbers refer to ``docs/copos_reference.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch as th

__all__ = ["EtaSearchResult", "conjugate_gradient", "eta_search"]


@dataclass
class EtaSearchResult:
    """Outcome of :func:`eta_search`.

    :param eta: the returned η (overwritten on every accepted trial, as in the original)
    :param accepted: whether a candidate was accepted (else the old parameters are kept)
    :param best: payload of the best accepted candidate (``None`` if rejected)
    :param best_kl: KL of the best candidate (NaN if rejected)
    :param best_gain: surrogate of the best candidate (−1e20 if rejected)
    :param trials: ``(η', kl, gain, feasible)`` of every trial, in order
    """

    eta: float
    accepted: bool
    best: Any = None
    best_kl: float = float("nan")
    best_gain: float = -1e20
    trials: list[tuple[float, float, float, bool]] = field(default_factory=list)


def eta_search(
    eta: float,
    evaluate: Callable[[float], tuple[float, float, Any]],
    eps: float,
    n_trials: int = 10,
    ratio_bounds: tuple[float, float] = (0.1, 10.0),
) -> EtaSearchResult:
    """
    The original ``eta_search`` (§5), reproduced exactly: the trial values **compound**,
    because η is overwritten on every accepted trial and the next trial is ``r · η``.

    :param eta: the dual's η
    :param evaluate: ``η' -> (gain, kl, payload)``: the surrogate and mean KL(π_old‖π') of the
        candidate ``θ' = (η'θ₀ + w_θ)/(η' + ω), β' = β₀ + w_β/η'``, and anything to keep for it
    :param eps: KL bound ε
    :param n_trials: number of trials (10)
    :param ratio_bounds: initial (lo, hi) of the ratio bisection ([0.1, 10])
    :return: the search result
    """
    lo, hi = ratio_bounds
    r = hi
    best, best_gain, best_kl = None, -1e20, float("nan")
    result = EtaSearchResult(eta=eta, accepted=False)
    for _ in range(n_trials):
        eta_try = r * eta
        gain, kl, payload = evaluate(eta_try)
        feasible = (not math.isnan(kl)) and kl <= eps
        result.trials.append((eta_try, kl, gain, feasible))
        if feasible:
            if (not math.isnan(gain)) and gain > best_gain:
                eta, best, best_gain, best_kl = eta_try, payload, gain, kl
            hi = r
        else:
            lo = r
        r = 0.5 * (lo + hi)
    result.eta = eta
    # "if best is None or best's kl ≥ ε: keep (θ0, β0)"
    if best is not None and best_kl < eps:
        result.accepted, result.best, result.best_kl, result.best_gain = (
            True,
            best,
            best_kl,
            best_gain,
        )
    return result


def conjugate_gradient(
    matvec: Callable[[th.Tensor], th.Tensor],
    b: th.Tensor,
    max_iter: int = 10,
    residual_tol: float = 1e-10,
) -> th.Tensor:
    """baselines' ``common/cg.py``: solve ``A x = b`` starting at x = 0 (deterministic; unlike
    sb3-contrib's solver, which starts at ``1e-4·randn``), stop when ``rᵀr < residual_tol``."""
    x = th.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rdotr = r.dot(r)
    for _ in range(max_iter):
        if rdotr < residual_tol:
            break
        z = matvec(p)
        alpha = rdotr / p.dot(z)
        x += alpha * p
        r -= alpha * z
        new_rdotr = r.dot(r)
        p = r + (new_rdotr / rdotr) * p
        rdotr = new_rdotr
    return x
