"""SB3's SAC with less overhead per gradient step, the same mathematics (docs/speed.md).

With the thesis's SAC (256x256 networks, batch 256, one gradient step per environment step)
most of a step is spent outside the matrix products on a small CPU. :class:`FastSAC` changes
only how the work is done, never what is computed, so a run is bit-identical to SB3's SAC
with the same seed (``tests/test_fast_sac.py``):

- Adam with ``foreach=True``: one multi-tensor kernel per step instead of one per parameter
  (SB3 leaves PyTorch's CPU default, the per-parameter loop; the arithmetic is the same);
- the target networks' Polyak update as two ``torch._foreach`` calls over all parameters
  instead of two operations per parameter;
- the losses and the entropy coefficient kept as tensors during the gradient steps and read
  (``.item()``) once per ``train`` call, not four times per step;
- ``set_training_mode`` skipped when the policy has no layer that behaves differently in
  training (no batch norm, no dropout: the thesis's networks), where SB3 walks every module
  twice per step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.sac.policies import SACPolicy
from torch import nn
from torch.nn import functional as F

_MODE_DEPENDENT = (nn.modules.batchnorm._BatchNorm, nn.Dropout)


class FastSACPolicy(SACPolicy):
    """SB3's SAC ``MlpPolicy`` with multi-tensor Adam and a training-mode switch that is skipped
    where it changes nothing. Arguments as :class:`stable_baselines3.sac.policies.SACPolicy`."""

    def __init__(self, *args: Any, **kwargs: Any):
        optimizer_class = kwargs.get("optimizer_class", th.optim.Adam)
        if optimizer_class is th.optim.Adam:
            kwargs["optimizer_kwargs"] = {"foreach": True, **(kwargs.get("optimizer_kwargs") or {})}
        super().__init__(*args, **kwargs)
        self._mode_matters = any(isinstance(m, _MODE_DEPENDENT) for m in self.modules())

    def set_training_mode(self, mode: bool) -> None:
        if self._mode_matters:
            super().set_training_mode(mode)
        else:
            self.training = mode  # no layer reads it: leave the sub-modules alone


def _polyak(params: list[th.Tensor], targets: list[th.Tensor], tau: float) -> None:
    """``target = (1 - tau) * target + tau * param`` for all tensors at once (as SB3's
    ``polyak_update``: multiply, then add with ``alpha = tau``)."""
    with th.no_grad():
        th._foreach_mul_(targets, 1 - tau)
        th._foreach_add_(targets, params, alpha=tau)


class FastSAC(SAC):
    """:class:`stable_baselines3.SAC` with the same updates at less cost (module docstring)."""

    policy_aliases = {"MlpPolicy": FastSACPolicy}  # noqa: RUF012

    def _setup_model(self) -> None:
        super()._setup_model()
        self._critic_params = [p.data for p in self.critic.parameters()]
        self._target_params = [p.data for p in self.critic_target.parameters()]

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)

        logged: dict[str, list[th.Tensor]] = {
            "ent_coef_loss": [], "ent_coef": [], "actor_loss": [], "critic_loss": []
        }  # fmt: skip
        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()
            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            log_prob = log_prob.reshape(-1, 1)

            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                ent_coef_loss = -(
                    self.log_ent_coef * (log_prob + self.target_entropy).detach()
                ).mean()
                logged["ent_coef_loss"].append(ent_coef_loss.detach())
            else:
                ent_coef = self.ent_coef_tensor
            logged["ent_coef"].append(ent_coef.detach())
            if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(
                    replay_data.next_observations
                )
                next_q_values = th.cat(
                    self.critic_target(replay_data.next_observations, next_actions), dim=1
                )
                next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
                target_q_values = (
                    replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
                )

            current_q_values = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * sum(
                F.mse_loss(current_q, target_q_values) for current_q in current_q_values
            )
            logged["critic_loss"].append(critic_loss.detach())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            logged["actor_loss"].append(actor_loss.detach())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                _polyak(self._critic_params, self._target_params, self.tau)
                if self.batch_norm_stats:
                    _polyak(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for name, values in logged.items():
            if values:
                # as SB3: the mean of the steps' values read as Python floats (float64)
                steps = th.stack(values).cpu().numpy().astype(np.float64)
                self.logger.record(f"train/{name}", float(np.mean(steps)))
