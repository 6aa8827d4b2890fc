"""COPOS: COmpatible POlicy Search, as an SB3-compatible algorithm.

COPOS reuses TRPO's machinery (rollout, GAE, natural gradient by conjugate gradient on the
Fisher-vector product, separate critic) and only replaces the step: the natural gradient
``w = (F + λI)⁻¹ g`` is read as the weight vector of the compatible Q-function, two Lagrange
multipliers (η for the KL bound, ω for the entropy bound) come from a convex dual, and the
log-linear parameters θ and the hidden-layer parameters β get different updates (§0.1)::

    θ ← (η θ_old + w_θ) / (η + ω)          β ← β_old + w_β / η

Section (§n) and pitfall numbers refer to ``docs/copos_reference.md``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from guided_rl.algos.copos.dual import (
    DiscreteDualInputs,
    DualSolution,
    GaussianDualInputs,
    gaussian_candidate_valid,
    solve_dual,
)
from guided_rl.algos.copos.policies import CompatiblePolicy
from guided_rl.algos.copos.search import EtaSearchResult, conjugate_gradient, eta_search

__all__ = ["COPOS", "MODES", "make_fvp"]

SelfCOPOS = TypeVar("SelfCOPOS", bound="COPOS")

#: the two modes of the algorithm (§11)
MODES = ("faithful", "safe")

#: lower bound of η in the first dual solve; a solution this close to it means the KL bound is
#: slack and w/η is no trust-region step at all (the freeze of docs/copos.md, "Safe mode")
ETA_FLOOR = 1e-12
_ETA_DEGENERATE = 1e3 * ETA_FLOOR

#: what an iteration applied, logged as ``train/step_path`` (docs/copos.md, "Safe mode")
STEP_PATHS = ("copos", "search_best", "natural", "reverted", "skipped")


@dataclass
class _Batch:
    """One iteration's full batch, preprocessed once (the filter is fixed within ``train``)."""

    x: th.Tensor  # normalised observations
    actions: th.Tensor
    adv: th.Tensor
    returns: th.Tensor
    old: tuple[th.Tensor, ...]  # π_old distribution parameters (detached)
    logp_old: th.Tensor
    extra: dict[str, Any] = field(default_factory=dict)


def _flat_grad(out: th.Tensor, params: list[th.nn.Parameter], **kwargs: Any) -> th.Tensor:
    """Flat gradient with zeros for unused parameters (keeps the [β, θ] layout)."""
    grads = th.autograd.grad(out, params, allow_unused=True, **kwargs)
    return th.cat(
        [
            (g if g is not None else th.zeros_like(p)).reshape(-1)
            for g, p in zip(grads, params, strict=True)
        ]
    )


def make_fvp(
    policy: CompatiblePolicy, x: th.Tensor, old: tuple[th.Tensor, ...], damping: float
) -> Callable[..., th.Tensor]:
    """Fisher-vector product of §3 step 6: ``FVP(v) = ∇[(∇KL̄)·v] + λ v`` with
    ``KL̄ = mean KL(π_old‖π)`` over the (preprocessed) states ``x`` and π_old's distribution
    parameters ``old`` (summed over action dimensions); ``fvp(v, damping=False)`` omits λv."""
    params = policy.policy_params()
    kl = policy.kl_from(old, policy.dist_params_from(x)).mean()
    grad_kl = _flat_grad(kl, params, create_graph=True)
    damping_value = damping

    def fvp(v: th.Tensor, damping: bool = True) -> th.Tensor:
        hv = _flat_grad((grad_kl * v).sum(), params, retain_graph=True)
        return hv + damping_value * v if damping else hv

    return fvp


class COPOS(TRPO):
    """
    COmpatible POlicy Search (COPOS), Pajarinen et al. 2019; the main algorithm of the thesis.

    A subclass of sb3-contrib's TRPO that keeps its rollout collection, GAE, callbacks, logger
    and save/load, and replaces ``train()`` by the COPOS step of §3. Only ``Discrete``
    (softmax policy) and ``Box`` (Gaussian in natural parameters) action spaces are supported.

    :param policy: ``"MlpPolicy"`` or a subclass of :class:`CompatiblePolicy`
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: Step size of the value function's Adam optimizer (thesis 1e-3); it can be
        a function of the current progress remaining (from 1 to 0)
    :param n_steps: Steps per environment per iteration; the batch is ``n_steps * n_envs``
        (thesis: 5000 for LunarLander and RockSample, 2000 for MuJoCo)
    :param batch_size: Minibatch size of the value function (64); the last partial minibatch of
        each epoch is dropped, as in baselines' ``iterbatches``
    :param gamma: Discount factor (0.99)
    :param target_kl: KL bound ε (0.01); enforced as mean KL(π_old‖π) in the η search
    :param entropy_bound: Entropy bound β: a float ≥ 0 (bound on the mean entropy loss per
        iteration), ``"auto"`` (``2·H(π_0)/N_iter`` with ``N_iter = ceil(T / (n_steps·n_envs))``
        for the ``total_timesteps`` T of ``learn()``, §6), ``None`` (no entropy constraint,
        ω = 0) or ``"thesis"`` (default: 0.01 for Discrete, ``"auto"`` for Box, table A.1)
    :param cg_max_steps: Conjugate-gradient iterations (10)
    :param cg_damping: Damping λ of the Fisher-vector product (0.1)
    :param fisher_subsample: The Fisher uses every k-th sample of the (shuffled) batch (5);
        the gradient, the dual and the η search use the full batch
    :param n_critic_updates: Value-function epochs per iteration (5)
    :param gae_lambda: GAE λ (0.98)
    :param mode: ``"faithful"`` (default) reproduces the original implementation, quirks included;
        ``"safe"`` adds explicit dual constraints, a dual success check with a natural-gradient
        fallback, an η floor for the non-linear update, a final KL check and, instead of a revert, a
        backtracking natural-gradient step (docs/copos.md, "Safe mode never freezes")
    :param eta_search_iters: Trials of the η search (10)
    :param eta_ratio: Initial (lo, hi) ratio bracket of the η search ((0.1, 10))
    :param n_eta_rounds: Rounds of (η search, ω re-solve); default 1 (Discrete) or 2 (Box)
    :param safe_kl_factor: Safe mode reverts a final step whose KL exceeds ``safe_kl_factor·ε``
    :param use_sde: Must be False (gSDE is not supported)
    :param sde_sample_freq: Unused (kept for the SB3 signature)
    :param rollout_buffer_class: Rollout buffer class to use. If ``None``, it will be automatically selected.
    :param rollout_buffer_kwargs: Keyword arguments to pass to the rollout buffer on creation
    :param normalize_advantage: Whether to standardise the advantages (population std, §3 step 3)
    :param stats_window_size: Window size for the rollout logging, specifying the number of
        episodes to average the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
        (see :class:`CompatiblePolicy`; default 2x32 tanh for policy and value networks)
    :param verbose: the verbosity level: 0 no output, 1 info, 2 debug
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": CompatiblePolicy}
    policy: CompatiblePolicy

    def __init__(
        self,
        policy: str | type[CompatiblePolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        n_steps: int = 2000,
        batch_size: int = 64,
        gamma: float = 0.99,
        target_kl: float = 0.01,
        entropy_bound: float | str | None = "thesis",
        cg_max_steps: int = 10,
        cg_damping: float = 0.1,
        fisher_subsample: int = 5,
        n_critic_updates: int = 5,
        gae_lambda: float = 0.98,
        mode: str = "faithful",
        eta_search_iters: int = 10,
        eta_ratio: tuple[float, float] = (0.1, 10.0),
        n_eta_rounds: int | None = None,
        safe_kl_factor: float = 1.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        normalize_advantage: bool = True,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if use_sde:
            raise ValueError("COPOS does not support gSDE (use_sde=True)")
        if isinstance(entropy_bound, str) and entropy_bound not in ("auto", "thesis"):
            raise ValueError(
                f"entropy_bound must be a float >= 0, 'auto', 'thesis' or None, got {entropy_bound!r}"
            )
        if isinstance(entropy_bound, (int, float)) and (
            not math.isfinite(entropy_bound) or entropy_bound < 0
        ):
            raise ValueError(f"entropy_bound must be >= 0, got {entropy_bound}")
        if fisher_subsample < 1:
            raise ValueError(f"fisher_subsample must be >= 1, got {fisher_subsample}")
        # A clear error for unsupported action spaces before SB3's generic assertion
        action_space = getattr(env, "action_space", None)
        if action_space is not None:
            self._check_action_space(action_space)
        with warnings.catch_warnings():
            # The partial minibatch is dropped (baselines' iterbatches), TRPO's warning is moot.
            warnings.filterwarnings("ignore", message=".*mini-batch size.*")
            super().__init__(
                policy,
                env,
                learning_rate=learning_rate,
                n_steps=n_steps,
                batch_size=batch_size,
                gamma=gamma,
                cg_max_steps=cg_max_steps,
                cg_damping=cg_damping,
                n_critic_updates=n_critic_updates,
                gae_lambda=gae_lambda,
                use_sde=False,
                sde_sample_freq=sde_sample_freq,
                rollout_buffer_class=rollout_buffer_class,
                rollout_buffer_kwargs=rollout_buffer_kwargs,
                normalize_advantage=normalize_advantage,
                target_kl=target_kl,
                sub_sampling_factor=1,  # §8.2: never subsample g or the search
                stats_window_size=stats_window_size,
                tensorboard_log=tensorboard_log,
                policy_kwargs=policy_kwargs,
                verbose=verbose,
                seed=seed,
                device=device,
                _init_setup_model=False,
            )
        if getattr(self, "action_space", None) is not None:
            self._check_action_space(self.action_space)
        if not (
            isinstance(self.policy_class, type) and issubclass(self.policy_class, CompatiblePolicy)
        ):
            raise TypeError(
                f"COPOS needs a CompatiblePolicy (or 'MlpPolicy'), got {self.policy_class}"
            )
        self.mode = mode
        self.entropy_bound = entropy_bound
        self.fisher_subsample = int(fisher_subsample)
        self.eta_search_iters = int(eta_search_iters)
        self.eta_ratio = (float(eta_ratio[0]), float(eta_ratio[1]))
        self.n_eta_rounds = n_eta_rounds
        self.safe_kl_factor = float(safe_kl_factor)
        #: the β in use (float) or None (off); resolved from 'auto' by learn() / the first train()
        self.resolved_entropy_bound: float | None = None
        self._auto_n_iter: int | None = None
        self._initial_entropy: float | None = None
        #: mean policy entropy H_old of the last iteration's batch (read by the run loggers)
        self.last_entropy: float = float("nan")
        #: diagnostics of the last iteration (dual solutions, η search trials, ...)
        self.last_train_info: dict[str, Any] = {}
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup
    @staticmethod
    def _check_action_space(action_space: spaces.Space) -> None:
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise ValueError(
                f"COPOS supports only Discrete and Box action spaces, got {type(action_space).__name__}: "
                f"{action_space}"
            )

    @property
    def discrete(self) -> bool:
        """Whether the action space is Discrete (softmax policy)."""
        return isinstance(self.action_space, spaces.Discrete)

    @property
    def entropy_bound_spec(self) -> float | str | None:
        """The entropy bound as configured, with 'thesis' resolved (0.01 Discrete, 'auto' Box)."""
        if self.entropy_bound == "thesis":
            return 0.01 if self.discrete else "auto"
        return self.entropy_bound

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.policy, CompatiblePolicy):
            raise TypeError(f"COPOS needs a CompatiblePolicy, got {type(self.policy).__name__}")
        if not self.discrete and self._initial_entropy is None:
            self._initial_entropy = self.policy.entropy_const()  # H(π_0), §6
        spec = self.entropy_bound_spec
        if spec != "auto":
            self.resolved_entropy_bound = None if spec is None else float(spec)

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "COPOS",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> Self:
        """Train; resolves ``entropy_bound='auto'`` from ``total_timesteps`` first (§6,
        copos_reference pitfall 9). With ``reset_num_timesteps=False`` an already resolved β is
        kept, so the entropy schedule continues past the planned budget."""
        if self.entropy_bound_spec == "auto" and (
            reset_num_timesteps or self.resolved_entropy_bound is None
        ):
            batch = self.n_steps * self.n_envs
            # SB3 stops once num_timesteps ≥ T, i.e. after ceil(T / batch) iterations
            # (copos_reference pitfall 9)
            self._auto_n_iter = max(1, math.ceil(total_timesteps / batch))
            if self.discrete:
                self.resolved_entropy_bound = None  # resolved on the first batch (§11)
            else:
                assert self._initial_entropy is not None
                self.resolved_entropy_bound = 2.0 * self._initial_entropy / self._auto_n_iter
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ------------------------------------------------------------------ pieces of the step
    def _subsample(self, dist_params: tuple[th.Tensor, ...]) -> tuple[th.Tensor, ...]:
        k = self.fisher_subsample
        if self.discrete:
            return (dist_params[0][::k],)
        return dist_params[0][::k], dist_params[1]

    def _natural_gradient(self, batch: _Batch) -> tuple[th.Tensor, Any]:
        """§3 steps 5-7: g = ∇L at θ_old (full batch), the FVP on every k-th sample and
        w = CG(F + λI, g). Returns (g, fvp)."""
        policy = self.policy
        params = policy.policy_params()
        # §3 step 5: L = mean exp(log π − log π_old) Â with log π_old recomputed by π_old
        dist_params = policy.dist_params_from(batch.x)
        ratio = th.exp(policy.log_prob_from(dist_params, batch.actions) - batch.logp_old)
        g = _flat_grad((ratio * batch.adv).mean(), params)
        # §3 step 6: FVP on every k-th sample
        k = self.fisher_subsample
        fvp = make_fvp(policy, batch.x[::k], self._subsample(batch.old), self.cg_damping)
        return g.detach(), fvp

    def _dual_inputs(self, batch: _Batch, w: th.Tensor) -> DiscreteDualInputs | GaussianDualInputs:
        """§3 step 9 / §4.2-4.3: the dual inputs on the full batch at the old parameters."""
        policy = self.policy
        with th.no_grad():
            if self.discrete:
                logits, f_jvp = policy.logits_jvp(batch.x, w)
                logp = th.log_softmax(logits.double(), dim=-1)
                h_old = float(-(logp.exp() * logp).sum(-1).mean())
                return DiscreteDualInputs(
                    logp_old=logp.cpu().numpy(), F=f_jvp.double().cpu().numpy(), H_old=h_old
                )
            w_beta, w_theta = policy.split(w)
            w_p, w_k = policy.split_theta(w_theta)
            phi, f = policy.features_jvp(batch.x, w_beta)
            prec, ktprec = policy.natural_params()
            return GaussianDualInputs.from_features(
                phi=phi.double().cpu().numpy(),
                f=f.double().cpu().numpy(),
                p=prec.detach().double().cpu().numpy(),
                ktprec=ktprec.detach().double().cpu().numpy(),
                w_p=w_p.double().cpu().numpy(),
                W=w_k.double().cpu().numpy(),
            )

    def _solve(
        self,
        inp: DiscreteDualInputs | GaussianDualInputs,
        beta: float | None,
        eta_hat: float | None = None,
    ) -> DualSolution:
        """§4.4 settings: first solve (eta_hat None) or re-solve with η pinned to η̂ ± 1e-3."""
        kind = "discrete" if self.discrete else "gaussian"
        safe = self.mode == "safe"
        omega0 = 0.5 if self.discrete else 2.0
        if eta_hat is None:
            x0 = (1.0, 0.5) if self.discrete else (0.5, 2.0)
            return solve_dual(
                kind,
                inp,
                self.target_kl,
                beta,
                x0=x0,
                eta_bounds=(ETA_FLOOR, None),
                ftol=1e-12,
                safe=safe,
            )
        lo = eta_hat - 1e-3
        if not self.discrete:
            # the Gaussian re-solve floors η; the discrete one does not (copos_reference pitfall 5)
            lo = max(lo, 1e-12)
        return solve_dual(
            kind,
            inp,
            self.target_kl,
            beta,
            x0=(eta_hat, omega0),
            eta_bounds=(lo, eta_hat + 1e-3),
            ftol=1e-16,
            safe=safe,
        )

    def _candidate(
        self, flat_old: th.Tensor, w: th.Tensor, eta: float, omega: float, eta_beta_floor: float
    ) -> th.Tensor:
        """θ' = (η θ_old + w_θ)/(η + ω) (log-linear), β' = β_old + w_β / η (non-linear), §0.1.
        In safe mode the non-linear update uses max(η, floor) (copos_reference pitfall 3).
        Float64 arithmetic."""
        policy = self.policy
        old64, w64 = flat_old.double(), w.double()
        beta_old, theta_old = policy.split(old64)
        w_beta, w_theta = policy.split(w64)
        eta_beta = max(eta, eta_beta_floor) if eta_beta_floor > 0 else eta
        theta_new = (eta * theta_old + w_theta) / (eta + omega)
        beta_new = beta_old + w_beta / eta_beta
        return th.cat([beta_new, theta_new]).to(flat_old.dtype)

    def _evaluate(self, batch: _Batch, flat: th.Tensor) -> tuple[float, float, float]:
        """(surrogate L, mean KL(π_old‖π), mean entropy) of the parameters ``flat`` on the full
        batch; NaN when the parameters do not define a distribution (copos_reference pitfall 7)."""
        policy = self.policy
        if not bool(th.isfinite(flat).all()):
            return float("nan"), float("nan"), float("nan")
        params = policy.unflatten(flat)
        if not self.discrete and not bool((params[policy.n_beta_tensors] > 0).all()):
            return float("nan"), float("nan"), float("nan")
        with th.no_grad():
            dist_params = policy.dist_params_from(batch.x, params)
            logp = policy.log_prob_from(dist_params, batch.actions)
            surr = float((th.exp(logp - batch.logp_old) * batch.adv).mean())
            kl = float(policy.kl_from(batch.old, dist_params).mean())
            ent = float(policy.entropy_from(dist_params).mean())
        return surr, kl, ent

    def _natural_step(
        self,
        batch: _Batch,
        flat_old: th.Tensor,
        w: th.Tensor,
        fvp: Any,
        beta: float | None,
        h_old: float,
    ) -> tuple[th.Tensor | None, int]:
        """Safe mode's fallback instead of a revert: the COPOS step with ω = 0 along w, i.e.
        ``θ_old + 2⁻ᵏ·w/η_nat`` with ``η_nat = sqrt(wᵀ(F+λI)w / 2ε)``, for k = 0..9. The first
        candidate with a finite KL ≤ ``safe_kl_factor``·ε, a surrogate ≥ the old one and
        (Discrete, β set) an entropy loss ≤ β is returned with its k; ``(None, -1)`` if none."""
        eps = self.target_kl
        eta_nat = math.sqrt(max(float(w.dot(fvp(w))), 1e-20) / (2.0 * eps))
        surr_old, _, _ = self._evaluate(batch, flat_old)
        old64, w64 = flat_old.double(), w.double()
        for k in range(10):
            cand = (old64 + (0.5**k / eta_nat) * w64).to(flat_old.dtype)
            surr, kl, ent = self._evaluate(batch, cand)
            ok = math.isfinite(kl) and math.isfinite(surr) and kl <= self.safe_kl_factor * eps
            ok = ok and surr >= surr_old
            if self.discrete and beta is not None:
                ok = ok and h_old - ent <= beta
            if ok:
                return cand, k
        return None, -1

    def _update_critic(self, batch: _Batch) -> list[float]:
        """§3 step 11: epochs of shuffled minibatches, the partial one dropped; Adam on (V − R)²."""
        policy = self.policy
        n = batch.x.shape[0]
        bs = min(self.batch_size, n)
        x = batch.x.to(policy.value_net.weight.dtype)
        losses = []
        for _ in range(self.n_critic_updates):
            perm = th.as_tensor(np.random.permutation(n), device=x.device)
            for start in range(0, n - bs + 1, bs):
                idx = perm[start : start + bs]
                values = policy.value_net(policy.vf_features(x[idx])).flatten()
                loss = F.mse_loss(values, batch.returns[idx].to(values.dtype))
                policy.optimizer.zero_grad()
                loss.backward()
                policy.optimizer.step()
                losses.append(loss.item())
        return losses

    # ------------------------------------------------------------------ train
    def train(self) -> None:
        """One COPOS iteration on the collected rollout buffer (§3 steps 3-11)."""
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        safe = self.mode == "safe"
        eps = self.target_kl
        info: dict[str, Any] = {"mode": self.mode}

        data = next(iter(self.rollout_buffer.get(batch_size=None)))
        actions = data.actions.long().flatten() if self.discrete else data.actions
        adv = data.advantages
        if self.normalize_advantage:
            # §3 step 3: standardise with the population std of the whole batch
            adv = (adv - adv.mean()) / max(float(adv.std(unbiased=False)), 1e-8)
        # §3 step 4: update the obs filter with the raw batch; π_old uses the updated filter
        policy.update_obs_filter(data.observations)
        x = policy.preprocess(data.observations)
        flat_old = policy.get_flat_params()
        with th.no_grad():
            # clone: the Gaussian's old precision *is* the ``prec`` parameter, and a detached view
            # would follow it when the step is applied (the logged KL of the applied step read 0)
            old = tuple(t.detach().clone() for t in policy.dist_params_from(x))
            logp_old = policy.log_prob_from(old, actions)
            h_old = float(policy.entropy_from(old).mean())
        batch = _Batch(
            x=x,
            actions=actions,
            adv=adv.to(x.dtype),
            returns=data.returns,
            old=old,
            logp_old=logp_old,
        )
        self.last_entropy = h_old

        # entropy bound β; discrete 'auto' uses H₀ averaged over the first batch (§11)
        if self.entropy_bound_spec == "auto" and self.resolved_entropy_bound is None:
            if self._auto_n_iter is None:
                raise RuntimeError(
                    "entropy_bound='auto' needs learn(total_timesteps) to be resolved"
                )
            h0 = h_old if self.discrete else float(self._initial_entropy)  # type: ignore[arg-type]
            self.resolved_entropy_bound = 2.0 * h0 / self._auto_n_iter
        beta = self.resolved_entropy_bound

        # §3 steps 5-7
        g, fvp = self._natural_gradient(batch)
        eta = omega = float("nan")
        dual_success = float("nan")
        search_accepted = 0.0
        reverted = 0.0
        eta_beta_floor = 0.0
        search_kl = float("nan")
        applied = flat_old
        step_path, backtracks = "skipped", -1
        if np.allclose(g.cpu().numpy(), 0.0):
            info["skipped"] = True  # §3 step 5: skip to the critic
        else:
            w = conjugate_gradient(fvp, g, max_iter=self.cg_max_steps)  # §3 step 7, zero start
            assert bool(th.isfinite(w).all()), "COPOS: the natural gradient w is not finite"
            w = w.detach()
            # §3 steps 8-9
            inp = self._dual_inputs(batch, w)
            sol = self._solve(inp, beta)
            solutions = [sol]
            eta, omega = sol.eta, sol.omega
            if safe:
                n_beta = policy.n_beta
                if n_beta > 0:
                    # η floor for the non-linear update: the TRPO-equivalent sqrt(w_βᵀF_ββw_β/2ε)
                    w_b = th.cat([w[:n_beta], th.zeros_like(w[n_beta:])])
                    quad = float(w_b.dot(fvp(w_b, damping=False)))
                    eta_beta_floor = math.sqrt(max(quad, 0.0) / (2.0 * eps))
                if not sol.success:
                    # Dual success check: fall back to the natural-gradient step, ω = 0
                    eta = math.sqrt(max(float(w.dot(fvp(w))), 1e-20) / (2.0 * eps))
                    omega = 0.0
                    if not self.discrete:
                        for _ in range(200):
                            if gaussian_candidate_valid(eta, omega, inp):  # type: ignore[arg-type]
                                break
                            eta *= 2.0
            # §3 step 10: rounds of (η search, ω re-solved with η pinned)
            rounds = self.n_eta_rounds or (1 if self.discrete else 2)
            search: EtaSearchResult | None = None
            for _ in range(rounds):
                omega_now = omega

                def evaluate(
                    eta_try: float, omega_now: float = omega_now
                ) -> tuple[float, float, Any]:
                    cand = self._candidate(flat_old, w, eta_try, omega_now, eta_beta_floor)
                    surr, kl, _ = self._evaluate(batch, cand)
                    return surr, kl, cand

                search = eta_search(
                    eta, evaluate, eps, n_trials=self.eta_search_iters, ratio_bounds=self.eta_ratio
                )
                eta = search.eta
                # the parameters are "restored" (candidates never touched them); re-solve ω
                sol = self._solve(inp, beta, eta_hat=eta)
                solutions.append(sol)
                if safe and not sol.success:
                    pass  # keep the previous ω; the final KL check below guards the step
                else:
                    eta, omega = sol.eta, sol.omega
            assert search is not None
            search_accepted = float(search.accepted)
            search_kl = search.best_kl
            dual_success = float(all(s.success for s in solutions))
            info.update(solutions=solutions, search=search)
            # Final update, applied unconditionally in faithful mode (§5)
            step_path = "copos"
            applied = self._candidate(flat_old, w, eta, omega, eta_beta_floor)
            surr_new, kl_new, _ = self._evaluate(batch, applied)
            if safe:
                final_ok = (
                    math.isfinite(kl_new)
                    and math.isfinite(surr_new)
                    and kl_new <= self.safe_kl_factor * eps
                )
                degenerate = solutions[0].eta <= _ETA_DEGENERATE or not search.accepted
                if not degenerate and not final_ok:
                    applied, step_path = search.best, "search_best"  # a COPOS step with KL < ε
                elif degenerate:
                    # The dual gave no trust-region step: reverting here would hand the next
                    # iteration the same policy, hence nearly the same batch (the freeze).
                    applied, backtracks = self._natural_step(batch, flat_old, w, fvp, beta, h_old)
                    step_path = "reverted" if applied is None else "natural"
                    applied = flat_old if applied is None else applied
                reverted = float(step_path == "reverted")
            elif not math.isfinite(kl_new):
                # Not in the original (whose run would then sample NaN actions): parameters that
                # define no distribution (e.g. prec ≤ 0, copos_reference pitfall 7) are never
                # applied.
                reverted = 1.0
                applied, step_path = flat_old, "reverted"
                warnings.warn(
                    "COPOS: the final update gives an invalid policy; keeping the old parameters",
                    stacklevel=2,
                )
            policy.set_flat_params(applied)
        surr_applied, kl_applied, h_new = self._evaluate(batch, policy.get_flat_params())

        # §3 step 11: critic
        value_losses = self._update_critic(batch)
        self._n_updates += 1
        explained_var = explained_variance(
            self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()
        )
        info.update(
            eta=eta,
            omega=omega,
            kl=kl_applied,
            search_kl=search_kl,
            entropy_before=h_old,
            entropy_after=h_new,
            surrogate_gain=surr_applied - float(batch.adv.mean()),
            dual_success=dual_success,
            search_accepted=search_accepted,
            reverted=reverted,
            eta_beta_floor=eta_beta_floor,
            entropy_bound=beta,
            step_path=step_path,
            backtracks=backtracks,
        )
        self.last_train_info = info

        # Logs
        rec = self.logger.record
        rec("train/mode", self.mode, exclude=("tensorboard",))
        rec("train/kl", kl_applied)
        rec("train/search_kl", search_kl)
        rec("train/entropy_before", h_old)
        rec("train/entropy_after", h_new)
        rec("train/entropy_loss", h_old - h_new)
        rec("train/entropy_bound", float("nan") if beta is None else beta)
        rec("train/eta", eta)
        rec("train/omega", omega)
        rec("train/dual_success", dual_success)
        rec("train/search_accepted", search_accepted)
        rec("train/surrogate_gain", info["surrogate_gain"])
        rec("train/reverted", reverted)
        rec("train/step_path", step_path, exclude=("tensorboard",))
        rec("train/backtracks", backtracks)
        if safe:
            rec("train/eta_beta_floor", eta_beta_floor)
        rec("train/value_loss", float(np.mean(value_losses)) if value_losses else float("nan"))
        rec("train/explained_variance", explained_var)
        if not self.discrete:
            rec("train/std", float(th.rsqrt(policy.head.prec.detach()).mean()))
        rec("train/n_updates", self._n_updates, exclude="tensorboard")
