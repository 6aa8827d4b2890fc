"""Compatible policies for COPOS (copos_reference §2).

The policy is log-linear in its last-layer ("compatible") parameters θ given the features
``φ_β(s)`` of a small tanh network with parameters β:

* Discrete actions: softmax over ``φ_β(s) θ`` with ``θ ∈ R^{d×|A|}`` and no bias.
* Box actions: a diagonal Gaussian in natural parameters, a state-independent precision ``prec``
  and ``ktprec = Kᵀ Σ⁻¹``; the mean is ``φ_β(s) · (ktprec / prec)`` and ``log σ = −½ log prec``.

The flat parameter order used by COPOS is ``[β..., θ...]`` where θ is ``[theta]`` (discrete) or
``[prec, ktprec]`` (continuous). Observations (Box) pass through a running mean/std filter kept
in registered buffers (so ``save``/``load`` keeps it), updated once per iteration by COPOS.
The value function is a separate network that shares the filter.

Section (§n) and pitfall numbers refer to ``docs/copos_reference.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import (
    CategoricalDistribution,
    DiagGaussianDistribution,
    Distribution,
)
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn
from torch.distributions import Categorical, Normal
from torch.func import functional_call, jvp

from guided_rl.algos.stats_cache import cached_by_version

__all__ = [
    "CompatiblePolicy",
    "MlpPolicy",
    "categorical_entropy",
    "categorical_kl",
    "gaussian_entropy",
    "gaussian_kl",
    "gaussian_log_prob",
    "normc_",
]

LOG_2PI = math.log(2.0 * math.pi)


def normc_(weight: th.Tensor, std: float = 1.0) -> th.Tensor:
    """baselines' ``normc_initializer`` (§2): Gaussian, then each unit's incoming weight
    vector scaled to norm ``std``. torch ``Linear.weight`` is (out, in), so rows are normalised."""
    with th.no_grad():
        weight.normal_()
        weight.mul_(std / weight.pow(2).sum(dim=1, keepdim=True).sqrt())
    return weight


def _mlp(in_dim: int, sizes: list[int], activation_fn: type[nn.Module]) -> nn.Sequential:
    layers: list[nn.Module] = []
    last = in_dim
    for size in sizes:
        linear = nn.Linear(last, size)
        normc_(linear.weight, 1.0)
        nn.init.zeros_(linear.bias)
        layers += [linear, activation_fn()]
        last = size
    return nn.Sequential(*layers)


# ---------------------------------------------------------------------------------------------
# Closed-form quantities on distribution parameters (sum over action dimensions, §0.7 /
# copos_reference pitfall 2)
# ---------------------------------------------------------------------------------------------
def categorical_kl(logits_p: th.Tensor, logits_q: th.Tensor) -> th.Tensor:
    """Per-state KL(p‖q) of two softmax distributions given their logits, shape (N,)."""
    logp = th.log_softmax(logits_p, dim=-1)
    logq = th.log_softmax(logits_q, dim=-1)
    return (logp.exp() * (logp - logq)).sum(dim=-1)


def categorical_entropy(logits: th.Tensor) -> th.Tensor:
    """Per-state entropy of a softmax distribution, shape (N,)."""
    logp = th.log_softmax(logits, dim=-1)
    return -(logp.exp() * logp).sum(dim=-1)


def gaussian_kl(
    mean_p: th.Tensor, prec_p: th.Tensor, mean_q: th.Tensor, prec_q: th.Tensor
) -> th.Tensor:
    """Per-state KL(p‖q) of diagonal Gaussians given means (N, A) and precisions (A,), summed over
    action dimensions (§0.7). NaN when a precision is not positive (copos_reference pitfall 7)."""
    ratio = prec_q / prec_p  # σ_p² / σ_q²
    kl = 0.5 * (ratio + prec_q * (mean_p - mean_q) ** 2 - 1.0 - th.log(ratio))
    return kl.sum(dim=-1)


def gaussian_entropy(prec: th.Tensor) -> th.Tensor:
    """Entropy ``½ Σ_i log(2πe / p_i)`` of a diagonal Gaussian with precision ``prec`` (A,)."""
    return 0.5 * (LOG_2PI + 1.0 - th.log(prec)).sum(dim=-1)


def gaussian_log_prob(actions: th.Tensor, mean: th.Tensor, prec: th.Tensor) -> th.Tensor:
    """log N(a | mean, diag(1/prec)), summed over action dimensions, shape (N,)."""
    return (-0.5 * prec * (actions - mean) ** 2 + 0.5 * th.log(prec) - 0.5 * LOG_2PI).sum(dim=-1)


class CompatiblePolicy(BasePolicy):
    """
    Actor-critic policy with a compatible (log-linear last layer) actor for COPOS (§2).

    :param observation_space: Observation space (Box, Discrete, MultiDiscrete or MultiBinary;
        Box observations go through the running filter, the discrete ones are one-hot encoded)
    :param action_space: Action space, ``Discrete`` (softmax policy) or ``Box`` (Gaussian in
        natural parameters)
    :param lr_schedule: Learning-rate schedule of the value-function optimizer
    :param net_arch: Hidden layer sizes, either a list used for both networks or
        ``dict(pi=[...], vf=[...])``. Default 2x32 for both (thesis).
    :param activation_fn: Activation function of the hidden layers (default ``nn.Tanh``)
    :param init_std: Initial standard deviation of the Gaussian policy (precision ``1/init_std²``)
    :param theta_init: Half-width of the uniform initialisation of the softmax weights θ
    :param obs_filter: Whether to normalise Box observations with the running mean/std filter
    :param clip_obs: Clip range of the normalised observations
    :param use_sde: Must be False (gSDE is not compatible with COPOS)
    :param squash_output: Must be False
    :param optimizer_class: Optimizer of the value function (over the value parameters only,
        copos_reference pitfall 14)
    :param optimizer_kwargs: Keyword arguments of the optimizer, default ``{"eps": 1e-8}`` (§0.5)
    :param normalize_images: Unused (kept for the SB3 signature); images are not supported specially
    :param actor_input: ``(start, stop)``: the part of the (filtered) observation the policy
        reads; ``None``: all of it. Asymmetric methods (docs/methods.md) set it.
    :param critic_input: ``(start, stop)``: the part the value function reads; ``None``: all.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        init_std: float = 1.0,
        theta_init: float = 0.1,
        obs_filter: bool = True,
        clip_obs: float = 5.0,
        use_sde: bool = False,
        squash_output: bool = False,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = False,
        actor_input: tuple[int, int] | None = None,
        critic_input: tuple[int, int] | None = None,
    ):
        if use_sde:
            raise ValueError(
                "COPOS / CompatiblePolicy does not support gSDE: use_sde must be False"
            )
        if squash_output:
            raise ValueError("CompatiblePolicy does not support squash_output=True")
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise ValueError(
                f"CompatiblePolicy supports only Discrete and Box action spaces, got {action_space}"
            )
        if isinstance(observation_space, spaces.Dict):
            raise ValueError(
                f"CompatiblePolicy does not support Dict observation spaces: {observation_space}"
            )
        if optimizer_kwargs is None:
            optimizer_kwargs = {"eps": 1e-8} if optimizer_class == th.optim.Adam else {}
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=False,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = dict(pi=[32, 32], vf=[32, 32])
        if isinstance(net_arch, (list, tuple)):
            net_arch = dict(pi=list(net_arch), vf=list(net_arch))
        self.net_arch = {"pi": list(net_arch.get("pi", [])), "vf": list(net_arch.get("vf", []))}
        self.activation_fn = activation_fn
        self.init_std = float(init_std)
        self.theta_init = float(theta_init)
        self.use_filter = bool(obs_filter) and isinstance(observation_space, spaces.Box)
        self.obs_filter = obs_filter
        self.clip_obs = float(clip_obs)
        self.use_sde = False
        self.discrete = isinstance(action_space, spaces.Discrete)
        self.actor_input = None if actor_input is None else tuple(actor_input)
        self.critic_input = None if critic_input is None else tuple(critic_input)
        self._build(lr_schedule)

    # ------------------------------------------------------------------ construction
    def _build(self, lr_schedule: Schedule) -> None:
        obs_dim = int(
            np.prod(
                preprocess_obs(
                    th.as_tensor(self.observation_space.sample()[None]), self.observation_space
                ).shape[1:]
            )
        )
        self.obs_dim = obs_dim
        # Running mean/std filter (§2): sum 0, sum of squares 1e-2, count 1e-2; float64.
        self.register_buffer("obs_sum", th.zeros(obs_dim, dtype=th.float64))
        self.register_buffer("obs_sumsq", th.full((obs_dim,), 1e-2, dtype=th.float64))
        self.register_buffer("obs_count", th.tensor(1e-2, dtype=th.float64))

        # β: the feature network φ_β(s) (registered first: flat order [β, θ])
        self.pi_features, pi_in = self._input_mlp("actor_input", self.actor_input, "pi")
        self.features_dim = self.net_arch["pi"][-1] if self.net_arch["pi"] else pi_in
        d = self.features_dim
        # θ: the log-linear head
        self.head = nn.Module()
        if self.discrete:
            n_act = int(self.action_space.n)
            self.action_dim = n_act
            self.action_dist: Distribution = CategoricalDistribution(n_act)
            theta = th.empty(d, n_act).uniform_(-self.theta_init, self.theta_init)
            self.head.theta = nn.Parameter(theta)  # §2: U(-0.1, 0.1), no bias
        else:
            act_dim = int(np.prod(self.action_space.shape))
            self.action_dim = act_dim
            self.action_dist = DiagGaussianDistribution(act_dim)
            prec = th.full((act_dim,), 1.0 / self.init_std**2)
            # precision, parametrised directly (copos_reference pitfall 7)
            self.head.prec = nn.Parameter(prec)
            self.head.ktprec = nn.Parameter((0.5 / d) * prec.expand(d, act_dim).clone())  # §2
        # Value function: separate network, normc(1.0) everywhere, linear output (§2)
        self.vf_features, vf_in = self._input_mlp("critic_input", self.critic_input, "vf")
        vf_dim = self.net_arch["vf"][-1] if self.net_arch["vf"] else vf_in
        self.value_net = nn.Linear(vf_dim, 1)
        normc_(self.value_net.weight, 1.0)
        nn.init.zeros_(self.value_net.bias)
        # Optimizer over the value parameters only (copos_reference pitfall 14)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.value_params(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _input_mlp(
        self, name: str, part: tuple[int, int] | None, arch: str
    ) -> tuple[nn.Module, int]:
        """The hidden layers of one network, reading ``part`` of the input (all of it: None)."""
        if part is None:
            return _mlp(self.obs_dim, self.net_arch[arch], self.activation_fn), self.obs_dim
        from guided_rl.algos.asymmetric import Take, check_slice

        start, stop = check_slice(name, part, self.obs_dim)
        layers = _mlp(stop - start, self.net_arch[arch], self.activation_fn)
        return nn.Sequential(Take(start, stop), *layers), stop - start

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                init_std=self.init_std,
                theta_init=self.theta_init,
                obs_filter=self.obs_filter,
                clip_obs=self.clip_obs,
                use_sde=False,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                actor_input=self.actor_input,
                critic_input=self.critic_input,
            )
        )
        return data

    # ------------------------------------------------------------------ caches (rollout fast path)
    # The parameter lists, the β names and the filter's (mean, std) are cached: iterating
    # ``named_parameters()`` and recomputing the filter on every rollout step dominated the cost of
    # ``forward`` (one observation per call). The Parameter objects never change identity
    # (``set_flat_params``/``load_state_dict`` copy in place); ``_apply`` (``.to()``, ``.double()``)
    # clears the caches, and the filter cache is keyed on the buffers' in-place version counters.
    def _apply(self, *args: Any, **kwargs: Any) -> CompatiblePolicy:
        self.__dict__["_param_cache"] = None
        self.__dict__["_filter_cache"] = None
        return super()._apply(*args, **kwargs)

    def _params_cached(
        self,
    ) -> tuple[tuple[nn.Parameter, ...], tuple[nn.Parameter, ...], tuple[str, ...]]:
        cache = self.__dict__.get("_param_cache")
        if cache is None:
            named = list(self.pi_features.named_parameters())
            beta = tuple(p for _, p in named)
            theta = (self.head.theta,) if self.discrete else (self.head.prec, self.head.ktprec)
            cache = (beta, theta, tuple(n for n, _ in named))
            self.__dict__["_param_cache"] = cache
        return cache

    # ------------------------------------------------------------------ parameters
    def beta_params(self) -> list[nn.Parameter]:
        """Hidden-layer (non-linear) parameters β, in flat order."""
        return list(self._params_cached()[0])

    def theta_params(self) -> list[nn.Parameter]:
        """Log-linear parameters θ: ``[theta]`` (discrete) or ``[prec, ktprec]`` (continuous)."""
        return list(self._params_cached()[1])

    def policy_params(self) -> list[nn.Parameter]:
        """All actor parameters in the flat order ``[β..., θ...]`` (§2)."""
        return self.beta_params() + self.theta_params()

    def value_params(self) -> list[nn.Parameter]:
        """Parameters of the value function."""
        return list(self.vf_features.parameters()) + list(self.value_net.parameters())

    @property
    def n_beta(self) -> int:
        return sum(p.numel() for p in self.beta_params())

    @property
    def n_beta_tensors(self) -> int:
        """Number of β tensors (the index of the first θ tensor in ``policy_params()``)."""
        return len(self._params_cached()[0])

    @property
    def n_theta(self) -> int:
        return sum(p.numel() for p in self.theta_params())

    def get_flat_params(self) -> th.Tensor:
        """Flat ``[β, θ]`` vector (a detached copy)."""
        return th.cat([p.detach().reshape(-1) for p in self.policy_params()])

    def set_flat_params(self, flat: th.Tensor) -> None:
        """Write a flat ``[β, θ]`` vector into the actor parameters."""
        with th.no_grad():
            for param, chunk in zip(self.policy_params(), self.unflatten(flat), strict=True):
                param.copy_(chunk)

    def unflatten(self, flat: th.Tensor) -> list[th.Tensor]:
        """Split a flat ``[β, θ]`` vector into tensors shaped like ``policy_params()``."""
        out, start = [], 0
        for param in self.policy_params():
            out.append(flat[start : start + param.numel()].view_as(param))
            start += param.numel()
        if start != flat.numel():
            raise ValueError(f"flat vector has {flat.numel()} entries, expected {start}")
        return out

    def split(self, flat: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``split(w)``: (w_β, w_θ), w_θ being the last ``n_theta`` entries (§2)."""
        n_beta = flat.numel() - self.n_theta
        return flat[:n_beta], flat[n_beta:]

    def split_theta(self, w_theta: th.Tensor) -> tuple[th.Tensor, ...]:
        """θ-part as ``(theta,)`` (discrete) or ``(w_prec (A,), W (d, A))`` (continuous)."""
        out, start = [], 0
        for param in self.theta_params():
            out.append(w_theta[start : start + param.numel()].view_as(param))
            start += param.numel()
        return tuple(out)

    # ------------------------------------------------------------------ observation filter
    @property
    def obs_mean(self) -> th.Tensor:
        return self.obs_sum / self.obs_count

    @property
    def obs_std(self) -> th.Tensor:
        # §2: std = sqrt(max(E[x²] − mean², 1e-2)), i.e. a floor of 0.1
        return th.sqrt(th.clamp(self.obs_sumsq / self.obs_count - self.obs_mean**2, min=1e-2))

    def _filter_stats(self) -> tuple[th.Tensor, th.Tensor]:
        """(obs_mean, obs_std), recomputed only when a filter buffer changed (in-place version
        counters: ``update_obs_filter`` and ``load_state_dict`` both bump them)."""
        bufs = (self.obs_sum, self.obs_sumsq, self.obs_count)
        return cached_by_version(self, "_filter_cache", bufs, lambda: (self.obs_mean, self.obs_std))

    def update_obs_filter(self, raw_obs: th.Tensor) -> None:
        """Add a batch of raw observations to the running filter (once per iteration, §2)."""
        if not self.use_filter:
            return
        x = preprocess_obs(raw_obs, self.observation_space).reshape(raw_obs.shape[0], -1).double()
        with th.no_grad():
            self.obs_sum += x.sum(dim=0)
            self.obs_sumsq += (x**2).sum(dim=0)
            self.obs_count += x.shape[0]

    def preprocess(self, obs: PyTorchObs) -> th.Tensor:
        """Raw observations -> network input: one-hot / flatten, then filter and clip (§2)."""
        x = preprocess_obs(obs, self.observation_space)  # type: ignore[arg-type]
        x = x.reshape(x.shape[0], -1)
        dtype = self._params_cached()[1][0].dtype
        if self.use_filter:
            mean, std = self._filter_stats()
            x = (x.double() - mean) / std
            x = th.clamp(x, -self.clip_obs, self.clip_obs)
        return x.to(dtype)

    # ------------------------------------------------------------------ functional forward
    def features_from(self, x: th.Tensor, beta: list[th.Tensor] | None = None) -> th.Tensor:
        """φ_β(x) for preprocessed input ``x``; ``beta`` replaces the β parameters if given."""
        if beta is None:
            return self.pi_features(x)
        names = self._params_cached()[2]
        return functional_call(self.pi_features, dict(zip(names, beta, strict=True)), (x,))

    def dist_params_from(
        self, x: th.Tensor, params: list[th.Tensor] | None = None
    ) -> tuple[th.Tensor, ...]:
        """Distribution parameters for preprocessed input ``x`` and (optionally) a parameter list
        in ``policy_params()`` order: ``(logits,)`` or ``(mean (N, A), prec (A,))``."""
        if params is None:
            # the module's own parameters: a plain forward (no functional_call), same numbers
            beta_p, theta_p, _ = self._params_cached()
            phi = self.pi_features(x)
            if self.discrete:
                return (phi @ theta_p[0],)
            prec, ktprec = theta_p
            return phi @ (ktprec / prec), prec
        n_beta = len(self._params_cached()[0])
        phi = self.features_from(x, params[:n_beta] if n_beta else None)
        if self.discrete:
            return (phi @ params[n_beta],)  # ψ(s) = φ_β(s) θ, no bias (§2)
        prec, ktprec = params[n_beta], params[n_beta + 1]
        return phi @ (ktprec / prec), prec  # μ(s) = φ_β(s) · (ktprec / prec) (§2)

    def _distribution_from_params(self, dist_params: tuple[th.Tensor, ...]) -> Distribution:
        """The SB3 distribution object, built as SB3's ``proba_distribution`` does (same
        tensors, same sampling) but without torch's argument validation (``validate_args=False``:
        the checks cost more than the sampling itself on one-observation rollout calls)."""
        dist = self.action_dist
        if self.discrete:
            dist.distribution = Categorical(logits=dist_params[0], validate_args=False)  # type: ignore[attr-defined]
            return dist
        mean, prec = dist_params
        log_std = -0.5 * th.log(prec)  # log σ = −½ log prec (§2)
        # as DiagGaussianDistribution.proba_distribution
        action_std = th.ones_like(mean) * log_std.exp()
        dist.distribution = Normal(mean, action_std, validate_args=False)  # type: ignore[attr-defined]
        return dist

    def log_prob_from(self, dist_params: tuple[th.Tensor, ...], actions: th.Tensor) -> th.Tensor:
        """log π(a|s) from distribution parameters; ``actions`` long (N,) or float (N, A)."""
        if self.discrete:
            logp = th.log_softmax(dist_params[0], dim=-1)
            return logp.gather(1, actions.long().reshape(-1, 1)).squeeze(1)
        mean, prec = dist_params
        return gaussian_log_prob(actions.reshape(mean.shape).to(mean.dtype), mean, prec)

    def kl_from(self, old: tuple[th.Tensor, ...], new: tuple[th.Tensor, ...]) -> th.Tensor:
        """Per-state KL(old‖new), summed over action dimensions, shape (N,)."""
        if self.discrete:
            return categorical_kl(old[0], new[0])
        return gaussian_kl(old[0], old[1], new[0], new[1])

    def entropy_from(self, dist_params: tuple[th.Tensor, ...]) -> th.Tensor:
        """Per-state entropy, shape (N,)."""
        if self.discrete:
            return categorical_entropy(dist_params[0])
        mean, prec = dist_params
        return gaussian_entropy(prec).expand(mean.shape[0])

    # ------------------------------------------------------------------ JVPs (§4.2, §4.3)
    def features_jvp(self, x: th.Tensor, w_beta: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """(φ_β(x), J_β φ_β(x) · w_β) by forward-mode AD; ``x`` preprocessed."""
        beta = [p.detach() for p in self.beta_params()]
        if not beta:
            phi = self.features_from(x)
            return phi, th.zeros_like(phi)
        tangents, start = [], 0
        for p in beta:
            tangents.append(w_beta[start : start + p.numel()].view_as(p).to(p.dtype))
            start += p.numel()
        return jvp(lambda *b: self.features_from(x, list(b)), tuple(beta), tuple(tangents))

    def logits_jvp(self, x: th.Tensor, w: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """(ψ(x), J_{β,θ} ψ(x) · w) for the softmax policy, w a flat ``[β, θ]`` vector (§4.2)."""
        assert self.discrete, "logits_jvp is only defined for the discrete policy"
        params = [p.detach() for p in self.policy_params()]
        tangents = [t.to(p.dtype) for t, p in zip(self.unflatten(w), params, strict=True)]
        return jvp(
            lambda *ps: self.dist_params_from(x, list(ps))[0], tuple(params), tuple(tangents)
        )

    def natural_params(self) -> tuple[th.Tensor, th.Tensor]:
        """(prec, ktprec) of the Gaussian policy."""
        assert not self.discrete
        return self.head.prec, self.head.ktprec

    def entropy_const(self) -> float:
        """Analytic (state-independent) entropy of the Gaussian policy."""
        assert not self.discrete
        return float(gaussian_entropy(self.head.prec.detach().double()))

    # ------------------------------------------------------------------ SB3 API
    def get_distribution(self, obs: PyTorchObs) -> Distribution:
        """The action distribution for raw observations ``obs``."""
        return self._distribution_from_params(self.dist_params_from(self.preprocess(obs)))

    def predict_values(self, obs: PyTorchObs) -> th.Tensor:
        """Value estimates, shape (N, 1)."""
        x = self.preprocess(obs)
        return self.value_net(self.vf_features(x.to(self.value_net.weight.dtype)))

    def forward(
        self, obs: th.Tensor, deterministic: bool = False
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Sample actions; return (actions, values, log-probabilities)."""
        x = self.preprocess(obs)
        dist = self._distribution_from_params(self.dist_params_from(x))
        actions = dist.get_actions(deterministic=deterministic)
        log_prob = dist.log_prob(actions)
        values = self.value_net(self.vf_features(x.to(self.value_net.weight.dtype)))
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob  # type: ignore[misc]

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.get_distribution(observation).get_actions(deterministic=deterministic)

    def evaluate_actions(
        self, obs: PyTorchObs, actions: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """(values, log π(a|s), entropy) for raw observations and actions."""
        x = self.preprocess(obs)
        dist_params = self.dist_params_from(x)
        if not self.discrete:
            actions = actions.reshape(actions.shape[0], -1)
        log_prob = self.log_prob_from(dist_params, actions)
        values = self.value_net(self.vf_features(x.to(self.value_net.weight.dtype)))
        return values, log_prob, self.entropy_from(dist_params)


MlpPolicy = CompatiblePolicy
