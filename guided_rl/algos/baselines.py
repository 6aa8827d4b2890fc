"""TRPO and PPO as the thesis ran them: OpenAI baselines' ``trpo_mpi`` and ``ppo2``, rebuilt on
sb3-contrib's TRPO and SB3's PPO (docs/baselines.md says what each differs from SB3 by).

- :class:`RunningObsFilter`: the running mean/std observation filter both originals use, kept in
  the policy's buffers, so ``model.save`` carries it and a loaded model acts the same.
- :class:`BaselinesTRPO`: ``trpo_mpi``'s step: the filter (clip ±5) updated once per iteration
  before π_old is recorded; the KL summed over action dimensions, averaged over states; the Fisher
  on every 5th sample; zero-start CG; the line search that accepts a finite step with
  KL ≤ 1.5 ε and a surrogate that did not decrease; the critic on shuffled minibatches of 64 with
  the last partial one dropped.
- :class:`BaselinesPPO`: ``ppo2`` behind ``VecNormalize``: observations normalised (clip ±10),
  rewards divided by the running std of the discounted return (clip ±10), and ppo2's value loss
  (:func:`ppo2_value_loss`: clipped around the old prediction, the larger error, halved).
- :class:`BaselinesRecurrentPPO`: RecurrentPPO (``FastRecurrentPPO``) behind the same
  ``VecNormalize`` as :class:`BaselinesPPO`: the thesis's PPO set-up with an LSTM's memory.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from stable_baselines3 import PPO
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import LinearSchedule, explained_variance
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from torch.nn import functional as F

from guided_rl.algos.copos.search import conjugate_gradient
from guided_rl.algos.fast_recurrent import FastRecurrentPPO
from guided_rl.algos.stats_cache import cached_by_version

__all__ = [
    "BaselinesPPO",
    "BaselinesRecurrentPPO",
    "BaselinesTRPO",
    "RunningObsFilter",
    "ppo2_value_loss",
]


class RunningObsFilter(BaseFeaturesExtractor):
    """``clip((x − mean) / std, ±clip)`` with running statistics in float64 buffers.

    Starts at mean 0 and variance 1 (``sum 0, sum of squares count0, count count0``);
    ``std = sqrt(max(E[x²] − mean², var_floor))``. baselines' ``RunningMeanStd`` (trpo_mpi):
    ``count0 = var_floor = 1e-2``, clip 5. ``VecNormalize`` (ppo2): ``count0 = 1e-4``, clip 10
    and an ε of 1e-8 under the square root, here a floor of 1e-8.
    The statistics change only through :meth:`update`, which the algorithm calls once per
    iteration, never inside ``forward``.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        clip: float = 5.0,
        var_floor: float = 1e-2,
        count0: float = 1e-2,
    ):
        dim = get_flattened_obs_dim(observation_space)
        super().__init__(observation_space, features_dim=dim)
        self.clip = float(clip)
        self.var_floor = float(var_floor)
        self.register_buffer("obs_sum", th.zeros(dim, dtype=th.float64))
        self.register_buffer("obs_sumsq", th.full((dim,), count0, dtype=th.float64))
        self.register_buffer("obs_count", th.tensor(count0, dtype=th.float64))

    @property
    def mean(self) -> th.Tensor:
        return self.obs_sum / self.obs_count

    @property
    def std(self) -> th.Tensor:
        var = self.obs_sumsq / self.obs_count - self.mean**2
        return th.sqrt(th.clamp(var, min=self.var_floor))

    def update(self, x: th.Tensor) -> None:
        """Add a batch of (preprocessed, flattened) observations to the statistics."""
        x = x.reshape(x.shape[0], -1).double()
        with th.no_grad():
            self.obs_sum += x.sum(dim=0)
            self.obs_sumsq += (x**2).sum(dim=0)
            self.obs_count += x.shape[0]

    def _stats(self) -> tuple[th.Tensor, th.Tensor]:
        """(mean, std), recomputed only when :meth:`update` or ``load_state_dict`` changed the
        statistics (:func:`~guided_rl.algos.stats_cache.cached_by_version`)."""
        buffers = (self.obs_sum, self.obs_sumsq, self.obs_count)
        return cached_by_version(self, "_stats_cache", buffers, lambda: (self.mean, self.std))

    def _apply(self, *args: Any, **kwargs: Any):
        self.__dict__["_stats_cache"] = None  # .to() / .double() replace the buffers
        return super()._apply(*args, **kwargs)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        x = observations.reshape(observations.shape[0], -1)
        mean, std = self._stats()
        z = (x.double() - mean) / std
        return th.clamp(z, -self.clip, self.clip).to(observations.dtype)


def with_obs_filter(policy_kwargs: dict[str, Any] | None, **filter_kwargs: Any) -> dict[str, Any]:
    """``policy_kwargs`` with a :class:`RunningObsFilter` (``filter_kwargs``) as the features
    extractor, unless they name one of their own."""
    kwargs = dict(policy_kwargs or {})
    kwargs.setdefault("features_extractor_class", RunningObsFilter)
    kwargs.setdefault("features_extractor_kwargs", filter_kwargs)
    return kwargs


def update_obs_filters(policy: Any, raw_obs: th.Tensor) -> None:
    """Update the policy's running observation filter(s): the shared one, or with
    ``share_features_extractor=False`` the critic's own one too (each object once)."""
    from stable_baselines3.common.preprocessing import preprocess_obs

    extractors = {
        id(e): e
        for e in (policy.features_extractor, getattr(policy, "vf_features_extractor", None))
        if isinstance(e, RunningObsFilter)
    }
    if extractors:
        obs = preprocess_obs(raw_obs, policy.observation_space)
        for extractor in extractors.values():
            extractor.update(obs)


def _torch_distribution(policy: Any, obs: th.Tensor) -> th.distributions.Distribution:
    """π(·|obs) as a fresh torch distribution. (SB3's ``get_distribution`` returns its one
    ``action_dist`` object, overwritten by the next call: never keep it as π_old.)"""
    return policy.get_distribution(obs).distribution


def _sum_dims(x: th.Tensor) -> th.Tensor:
    return x.sum(dim=-1) if x.dim() > 1 else x


def _summed_kl(old: th.distributions.Distribution, new: th.distributions.Distribution) -> th.Tensor:
    """Per-state KL(old‖new), summed over action dimensions (baselines' ``pd.kl``)."""
    return _sum_dims(th.distributions.kl_divergence(old, new))


def _log_prob(dist: th.distributions.Distribution, actions: th.Tensor) -> th.Tensor:
    return _sum_dims(dist.log_prob(actions))


def _record_fit_and_std(model: Any) -> None:
    """What both baselines log after an update: the critic's explained variance on the batch
    and, for Gaussian policies, the mean std."""
    buffer = model.rollout_buffer
    model.logger.record(
        "train/explained_variance",
        explained_variance(buffer.values.flatten(), buffer.returns.flatten()),
    )
    if hasattr(model.policy, "log_std"):
        model.logger.record("train/std", th.exp(model.policy.log_std).mean().item())


class BaselinesTRPO(TRPO):
    """TRPO with the step of OpenAI baselines' ``trpo_mpi`` (the thesis's TRPO baseline).

    Takes sb3-contrib TRPO's keywords; ``target_kl`` is the bound on the mean over states of the
    KL summed over action dimensions. Extra keywords:

    :param obs_clip: clip of the filtered observations (5); ``None`` disables the filter
    :param fisher_subsample: the Fisher-vector product uses every k-th sample (5)
    :param kl_tolerance: the line search accepts KL ≤ ``kl_tolerance · target_kl`` (1.5)
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        obs_clip: float | None = 5.0,
        fisher_subsample: int = 5,
        kl_tolerance: float = 1.5,
        **kwargs: Any,
    ):
        if obs_clip is not None:
            kwargs["policy_kwargs"] = with_obs_filter(
                kwargs.get("policy_kwargs"), clip=obs_clip, var_floor=1e-2, count0=1e-2
            )
        if fisher_subsample < 1:
            raise ValueError(f"fisher_subsample must be >= 1, got {fisher_subsample}")
        self.obs_clip = obs_clip
        self.fisher_subsample = int(fisher_subsample)
        self.kl_tolerance = float(kl_tolerance)
        super().__init__(policy, env, **kwargs)

    def _actor_params(self) -> list[th.nn.Parameter]:
        return [p for n, p in self.policy.named_parameters() if "value" not in n]

    def train(self) -> None:
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        data = next(iter(self.rollout_buffer.get(batch_size=None)))
        # Once per iteration, before π_old is recorded: old and new policy see the same filter.
        update_obs_filters(policy, data.observations)
        obs = data.observations
        actions = data.actions
        if isinstance(self.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        adv = data.advantages
        if self.normalize_advantage:
            adv = (adv - adv.mean()) / max(float(adv.std(unbiased=False)), 1e-8)
        params = self._actor_params()
        flat_before = th.nn.utils.parameters_to_vector(params).detach().clone()
        sub = obs[:: self.fisher_subsample]
        with th.no_grad():
            old = _torch_distribution(policy, obs)
            old_logp = _log_prob(old, actions)
            old_sub = _torch_distribution(policy, sub)

        def surrogate_and_kl() -> tuple[th.Tensor, th.Tensor]:
            dist = _torch_distribution(policy, obs)
            surr = (th.exp(_log_prob(dist, actions) - old_logp) * adv).mean()
            return surr, _summed_kl(old, dist).mean()

        surr, _ = surrogate_and_kl()
        surr_before = surr.item()
        g = th.cat([x.reshape(-1) for x in th.autograd.grad(surr, params)]).detach()
        accepted, steps_tried = 0.0, 0
        if not np.allclose(g.cpu().numpy(), 0.0):  # baselines: "Got zero gradient"
            kl_sub = _summed_kl(old_sub, _torch_distribution(policy, sub)).mean()
            grad_kl = th.cat(
                [x.reshape(-1) for x in th.autograd.grad(kl_sub, params, create_graph=True)]
            )

            def fvp(v: th.Tensor) -> th.Tensor:
                hv = th.autograd.grad((grad_kl * v).sum(), params, retain_graph=True)
                return th.cat([x.reshape(-1) for x in hv]).detach() + self.cg_damping * v

            stepdir = conjugate_gradient(fvp, g, max_iter=self.cg_max_steps)
            shs = 0.5 * float(stepdir.dot(fvp(stepdir)))
            fullstep = stepdir / math.sqrt(max(shs, 1e-20) / self.target_kl)
            stepsize = 1.0
            for _ in range(self.line_search_max_iter):
                steps_tried += 1
                th.nn.utils.vector_to_parameters(flat_before + stepsize * fullstep, params)
                with th.no_grad():
                    new_surr, kl = (float(t) for t in surrogate_and_kl())
                finite = math.isfinite(new_surr) and math.isfinite(kl)
                if finite and kl <= self.kl_tolerance * self.target_kl and new_surr >= surr_before:
                    accepted = 1.0
                    break
                stepsize *= self.line_search_shrinking_factor
            else:
                th.nn.utils.vector_to_parameters(flat_before, params)
        with th.no_grad():
            _, kl_applied = surrogate_and_kl()
        value_losses = self._update_critic(obs, data.returns)
        self._n_updates += 1
        rec = self.logger.record
        rec("train/kl", float(kl_applied))
        rec("train/line_search_accepted", accepted)
        rec("train/line_search_steps", steps_tried)
        rec("train/value_loss", float(np.mean(value_losses)) if value_losses else float("nan"))
        _record_fit_and_std(self)
        rec("train/n_updates", self._n_updates, exclude="tensorboard")

    def _update_critic(self, obs: th.Tensor, returns: th.Tensor) -> list[float]:
        """``n_critic_updates`` epochs of shuffled minibatches, the partial one dropped."""
        n = obs.shape[0]
        bs = min(self.batch_size, n)
        losses = []
        for _ in range(self.n_critic_updates):
            perm = th.as_tensor(np.random.permutation(n), device=obs.device)
            for start in range(0, n - bs + 1, bs):
                idx = perm[start : start + bs]
                values = self.policy.predict_values(obs[idx]).flatten()
                loss = F.mse_loss(values, returns[idx])
                self.policy.optimizer.zero_grad()
                loss.backward()
                self.policy.optimizer.step()
                losses.append(loss.item())
        return losses


class _ScaledRewards(VecEnvWrapper):
    """VecNormalize's reward half over ``venv``, with its statistics held by the algorithm
    (so they are saved with the model): ``r / sqrt(var(discounted return) + ε)``, clipped."""

    def __init__(self, venv: VecEnv, owner: Ppo2Normalisation):
        super().__init__(venv)
        self.owner = owner
        self._original_rewards = np.zeros(venv.num_envs)

    def reset(self):
        return self.venv.reset()

    def get_original_reward(self) -> np.ndarray:
        """The last step's rewards before scaling (``VecNormalize``'s name for it): what
        :class:`~guided_rl.experiments.logging.RunLogger` writes to ``episodes.csv``."""
        return self._original_rewards.copy()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._original_rewards = np.asarray(rewards, dtype=float)
        o = self.owner
        o.discounted_returns = o.discounted_returns * o.gamma + rewards
        o.return_rms.update(o.discounted_returns)
        scaled = np.clip(rewards / np.sqrt(o.return_rms.var + 1e-8), -o.reward_clip, o.reward_clip)
        o.discounted_returns[dones] = 0.0
        return obs, scaled.astype(np.float32), dones, infos


class Ppo2Normalisation:
    """``VecNormalize`` as ppo2 ran behind it, inside an on-policy algorithm: a running
    observation filter in the policy (clip ``obs_clip``; updated by
    :meth:`_update_obs_filter` after each iteration's epochs, so a batch is collected and
    trained on with the same statistics) and rewards divided by the running std of the
    discounted return (clip ``reward_clip``) while the env keeps the originals for the logs.
    ``None`` disables either half.

    :param obs_clip: clip of the filtered observations (10); ``None`` disables the filter
    :param reward_clip: clip of the scaled rewards (10); ``None`` disables reward scaling
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        obs_clip: float | None = 10.0,
        reward_clip: float | None = 10.0,
        **kwargs: Any,
    ):
        if obs_clip is not None:
            kwargs["policy_kwargs"] = with_obs_filter(
                kwargs.get("policy_kwargs"), clip=obs_clip, var_floor=1e-8, count0=1e-4
            )
        self.obs_clip = obs_clip
        self.reward_clip = reward_clip
        self.return_rms = RunningMeanStd(shape=())
        self.discounted_returns: np.ndarray | None = None
        super().__init__(policy, env, **kwargs)

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps) -> bool:
        if self.reward_clip is None:
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        if self.discounted_returns is None or len(self.discounted_returns) != env.num_envs:
            self.discounted_returns = np.zeros(env.num_envs)
        return super().collect_rollouts(
            _ScaledRewards(env, self), callback, rollout_buffer, n_rollout_steps
        )

    def _update_obs_filter(self) -> None:
        """Add the rollout's observations to the policy's filter statistics."""
        buffer = self.rollout_buffer
        update_obs_filters(
            self.policy,
            th.as_tensor(buffer.observations).reshape(buffer.buffer_size * buffer.n_envs, -1),
        )


def ppo2_value_loss(
    values: th.Tensor, old_values: th.Tensor, returns: th.Tensor, clip_range: float
) -> th.Tensor:
    """ppo2's critic loss: ``0.5 · mean(max((V − R)², (V_clip − R)²))`` with
    ``V_clip = V_old + clip(V − V_old, ±clip_range)``. Taking the larger error means the clip
    only ever removes the gradient of a prediction that moved past the clip *towards* R."""
    clipped = old_values + th.clamp(values - old_values, -clip_range, clip_range)
    return 0.5 * th.max((values - returns) ** 2, (clipped - returns) ** 2).mean()


class BaselinesPPO(Ppo2Normalisation, PPO):
    """PPO as baselines' ``ppo2`` ran it behind ``VecNormalize``: observations normalised with a
    running filter in the policy (clip ±10; updated after each iteration's epochs, so the batch is
    collected and trained on with the same statistics), rewards divided by the running std of
    the discounted return (clip ±10), and ppo2's minibatch step: :func:`ppo2_value_loss` times
    ``vf_coef`` (0.5), advantages standardised per minibatch with the population std, the
    gradient norm of all parameters clipped jointly. Episode returns are logged unscaled.

    :param obs_clip: clip of the filtered observations (10); ``None`` disables the filter
    :param reward_clip: clip of the scaled rewards (10); ``None`` disables reward scaling

    :param learning_rate_schedule: ``constant`` (the thesis's table A.2 and ppo2's ``run_mujoco.py``) or
        ``linear``: the step size falls linearly from ``learning_rate`` to 0 over the budget,
        as in baselines' later ``ppo2/defaults.py`` (``lr=lambda f: 3e-4 * f``)

    ``clip_range_vf`` (SB3's keyword) is the value clip; left ``None`` it is ``clip_range``, as
    in ppo2.
    """

    LR_SCHEDULES = ("constant", "linear")

    def __init__(
        self, policy: Any, env: Any, learning_rate_schedule: str = "constant", **kwargs: Any
    ):
        if learning_rate_schedule not in self.LR_SCHEDULES:
            raise ValueError(
                f"ppo: learning_rate_schedule must be one of {', '.join(self.LR_SCHEDULES)}, "
                f"got {learning_rate_schedule!r}"
            )
        if learning_rate_schedule == "linear":
            # SB3 calls it with progress_remaining, 1 at the start and 0 at the budget's end.
            kwargs["learning_rate"] = LinearSchedule(kwargs.get("learning_rate", 3e-4), 0.0, 1.0)
        self.learning_rate_schedule = learning_rate_schedule
        super().__init__(policy, env, **kwargs)  # Ppo2Normalisation takes obs_clip, reward_clip

    def _minibatch_loss(
        self, batch: Any, clip: float, clip_vf: float
    ) -> tuple[th.Tensor, dict[str, float]]:
        """ppo2's loss on one minibatch, and what it logs."""
        actions = batch.actions
        if isinstance(self.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        values, log_prob, entropy = self.policy.evaluate_actions(batch.observations, actions)
        adv = batch.advantages
        if self.normalize_advantage and len(adv) > 1:
            adv = (adv - adv.mean()) / (adv.std(unbiased=False) + 1e-8)
        log_ratio = log_prob - batch.old_log_prob
        ratio = th.exp(log_ratio)
        pg_loss = th.max(-adv * ratio, -adv * th.clamp(ratio, 1 - clip, 1 + clip)).mean()
        vf_loss = ppo2_value_loss(values.flatten(), batch.old_values, batch.returns, clip_vf)
        entropy_loss = -(entropy if entropy is not None else -log_prob).mean()
        loss = pg_loss + self.ent_coef * entropy_loss + self.vf_coef * vf_loss
        with th.no_grad():
            stats = {
                "policy_gradient_loss": pg_loss.item(),
                "value_loss": vf_loss.item(),
                "entropy_loss": entropy_loss.item(),
                "approx_kl": float(th.mean(th.exp(log_ratio) - 1 - log_ratio)),
                "clip_fraction": float(th.mean((th.abs(ratio - 1) > clip).float())),
            }
        return loss, stats

    def train(self) -> None:
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        progress = self._current_progress_remaining
        clip = float(self.clip_range(progress))
        clip_vf = clip if self.clip_range_vf is None else float(self.clip_range_vf(progress))
        logged: dict[str, list[float]] = {}
        for _ in range(self.n_epochs):
            stop = False
            for batch in self.rollout_buffer.get(self.batch_size):
                loss, stats = self._minibatch_loss(batch, clip, clip_vf)
                for key, value in stats.items():
                    logged.setdefault(key, []).append(value)
                if self.target_kl is not None and stats["approx_kl"] > 1.5 * self.target_kl:
                    stop = True  # SB3's early stop; ppo2 has none (target_kl None by default)
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if stop:
                break
        self._update_obs_filter()
        rec = self.logger.record
        for key, values in logged.items():
            rec(f"train/{key}", float(np.mean(values)))
        _record_fit_and_std(self)
        rec("train/clip_range", clip)
        rec("train/n_updates", self._n_updates, exclude="tensorboard")


class BaselinesRecurrentPPO(Ppo2Normalisation, FastRecurrentPPO):
    """RecurrentPPO (:class:`~guided_rl.algos.fast_recurrent.FastRecurrentPPO`) behind ppo2's
    ``VecNormalize``, as :class:`BaselinesPPO`: observations through a running filter in the
    policy (clip ±10, before the LSTM; updated after each iteration's epochs) and rewards
    divided by the running std of the discounted return (clip ±10); episode returns are logged
    unscaled. The thesis's PPO (table A.2) ran behind ``VecNormalize``, so a comparison of its
    window of frames with an LSTM's memory needs the same normalisation (docs/baselines.md).
    The loss is sb3-contrib's. ``obs_clip`` and ``reward_clip``: :class:`Ppo2Normalisation`.
    """

    def train(self) -> None:
        super().train()
        self._update_obs_filter()
