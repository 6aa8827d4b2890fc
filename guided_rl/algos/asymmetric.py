"""Policies whose actor and critic read different parts of one observation (docs/methods.md).

An asymmetric method's environments emit ``[actor observation | critic extra]``
(:class:`guided_rl.wrappers.critic.CriticObservation`). The policies here cut that vector:
the actor reads ``obs[actor_input[0]:actor_input[1]]``, the critic (value function or
Q-networks) ``obs[critic_input[0]:critic_input[1]]``. The algorithms stay unaware of it: PPO,
TRPO and COPOS compute their advantages from the critic's values as always, SAC its targets.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from stable_baselines3.sac.policies import SACPolicy
from torch import nn

from guided_rl.algos.baselines import RunningObsFilter
from guided_rl.algos.fast_recurrent import FastRecurrentPolicy
from guided_rl.algos.fast_sac import FastSACPolicy

Slice = tuple[int, int]


def check_slice(name: str, part: Any, size: int) -> Slice:
    """``part`` as a ``(start, stop)`` tuple inside an observation of ``size``."""
    try:
        start, stop = (int(v) for v in part)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (start, stop) pair, got {part!r}") from None
    if not 0 <= start < stop <= size:
        raise ValueError(f"{name} {(start, stop)} does not lie inside an observation of {size}")
    return start, stop


class Take(nn.Module):
    """``x[..., start:stop]``: the part of a flat observation (or feature vector) one net reads."""

    def __init__(self, start: int, stop: int):
        super().__init__()
        self.start, self.stop = int(start), int(stop)

    def forward(self, x: th.Tensor) -> th.Tensor:
        return x[..., self.start : self.stop]

    def extra_repr(self) -> str:
        return f"start={self.start}, stop={self.stop}"


class TakeExtractor(BaseFeaturesExtractor):
    """A features extractor that flattens the observation and keeps ``[start:stop]``."""

    def __init__(self, observation_space: spaces.Box, start: int, stop: int):
        super().__init__(observation_space, int(stop) - int(start))
        self.take = Take(start, stop)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.take(observations.flatten(1))


class FilteredTake(RunningObsFilter):
    """``[start:stop]`` of the observation through a running filter of that part alone: a
    recurrent policy's actor or critic part behind ppo2's ``VecNormalize``
    (:class:`~guided_rl.algos.baselines.BaselinesRecurrentPPO`). The filter is per dimension,
    so the part is normalised as a filter of the whole observation would, at the part's cost."""

    def __init__(self, observation_space: spaces.Box, start: int, stop: int, **filter_kwargs):
        start, stop = int(start), int(stop)
        low, high = observation_space.low.ravel(), observation_space.high.ravel()
        part = spaces.Box(low[start:stop], high[start:stop], dtype=observation_space.dtype)
        super().__init__(part, **filter_kwargs)
        self.take = Take(start, stop)

    def update(self, x: th.Tensor) -> None:
        super().update(self.take(x.flatten(1)))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return super().forward(self.take(observations.flatten(1)))


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` (PPO, TRPO) with the actor and the value net on their own parts.

    The features extractor (``Flatten``, or the baselines style's running observation filter)
    still sees the whole observation; its output is cut before the two MLPs.

    The other arguments are those of
    :class:`stable_baselines3.common.policies.ActorCriticPolicy`.

    Args:
        actor_input: ``(start, stop)`` of the features the policy net reads.
        critic_input: ``(start, stop)`` of the features the value net reads.
    """

    def __init__(self, *args: Any, actor_input: Slice, critic_input: Slice, **kwargs: Any):
        self.actor_input = tuple(actor_input)
        self.critic_input = tuple(critic_input)
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        actor = check_slice("actor_input", self.actor_input, self.features_dim)
        critic = check_slice("critic_input", self.critic_input, self.features_dim)
        # A list net_arch gives actor and critic separate layers of the same sizes (SB3 2.x
        # shares none), so each MLP below reads its own part either way.
        options = dict(net_arch=self.net_arch, activation_fn=self.activation_fn, device=self.device)
        pi = MlpExtractor(actor[1] - actor[0], **options)
        vf = MlpExtractor(critic[1] - critic[0], **options)
        pi.policy_net = nn.Sequential(Take(*actor), pi.policy_net)
        pi.value_net = nn.Sequential(Take(*critic), vf.value_net)
        pi.latent_dim_vf = vf.latent_dim_vf
        self.mlp_extractor = pi

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(actor_input=self.actor_input, critic_input=self.critic_input)
        return data


class AsymmetricSACPolicy(FastSACPolicy):
    """SB3's SAC ``MlpPolicy`` with the actor and the Q-networks on their own parts.

    The other arguments are those of :class:`stable_baselines3.sac.policies.SACPolicy`.

    Args:
        actor_input: ``(start, stop)`` of the observation the actor reads.
        critic_input: ``(start, stop)`` of the observation the Q-networks read.
    """

    def __init__(self, *args: Any, actor_input: Slice, critic_input: Slice, **kwargs: Any):
        self.actor_input = tuple(actor_input)
        self.critic_input = tuple(critic_input)
        if kwargs.get("share_features_extractor"):
            raise ValueError("an asymmetric SAC cannot share the features extractor")
        super().__init__(*args, **kwargs)

    def _part(self, name: str, part: Slice) -> TakeExtractor:
        size = int(spaces.flatdim(self.observation_space))
        return TakeExtractor(self.observation_space, *check_slice(name, part, size))

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None):
        return super().make_actor(features_extractor or self._part("actor_input", self.actor_input))

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None):
        return super().make_critic(
            features_extractor or self._part("critic_input", self.critic_input)
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(actor_input=self.actor_input, critic_input=self.critic_input)
        return data


class AsymmetricRecurrentPolicy(FastRecurrentPolicy):
    """sb3-contrib's ``MlpLstmPolicy`` (RecurrentPPO) with the actor's LSTM on the actor part
    and the critic's own LSTM (or, with ``enable_critic_lstm=False``, its linear layer) on the
    critic part: the critic's memory integrates the privileged part over the episode.

    The other arguments are those of
    :class:`sb3_contrib.common.recurrent.policies.RecurrentActorCriticPolicy`; the features
    extractor is never shared and the LSTM cannot be. Training runs the LSTMs over whole
    sequences (:class:`~guided_rl.algos.fast_recurrent.FastRecurrentPolicy`) in either style.

    Args:
        actor_input: ``(start, stop)`` of the observation the actor's LSTM reads.
        critic_input: ``(start, stop)`` of the observation the critic reads.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any,
        *args: Any,
        actor_input: Slice,
        critic_input: Slice,
        **kwargs: Any,
    ):
        if kwargs.get("shared_lstm"):
            raise ValueError("an asymmetric recurrent policy cannot share its LSTM")
        self.actor_input = tuple(actor_input)
        self.critic_input = tuple(critic_input)
        size = int(spaces.flatdim(observation_space))
        # make_features_extractor is called twice by ActorCriticPolicy: actor first, then critic
        self._parts = [
            check_slice("actor_input", actor_input, size),
            check_slice("critic_input", critic_input, size),
        ]
        kwargs["share_features_extractor"] = False
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)
        # sb3-contrib sizes the critic's input by the actor's features: size it by the critic's
        critic_dim = self.vf_features_extractor.features_dim
        actor_lstm = self.lstm_actor
        if self.lstm_critic is not None:
            self.lstm_critic = nn.LSTM(
                critic_dim,
                actor_lstm.hidden_size,
                num_layers=actor_lstm.num_layers,
                **self.lstm_kwargs,
            )
        else:
            self.critic = nn.Linear(critic_dim, actor_lstm.hidden_size)
        self.optimizer = self.optimizer_class(
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def make_features_extractor(self) -> TakeExtractor | FilteredTake:
        part = self._parts.pop(0)
        if issubclass(self.features_extractor_class, RunningObsFilter):  # the baselines style
            return FilteredTake(self.observation_space, *part, **self.features_extractor_kwargs)
        return TakeExtractor(self.observation_space, *part)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(actor_input=self.actor_input, critic_input=self.critic_input)
        return data


def asymmetric_policy(algorithm_class: type) -> type | str:
    """The policy (class, or ``"MlpPolicy"`` where the algorithm's own takes the slices) that an
    asymmetric method uses with ``algorithm_class``."""
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from guided_rl.algos.copos import COPOS

    if issubclass(algorithm_class, RecurrentPPO):
        return AsymmetricRecurrentPolicy
    if issubclass(algorithm_class, COPOS):
        return "MlpPolicy"  # CompatiblePolicy takes actor_input / critic_input itself
    if issubclass(algorithm_class, OffPolicyAlgorithm):
        if not issubclass(algorithm_class.policy_aliases.get("MlpPolicy", object), SACPolicy):
            raise ValueError(f"no asymmetric policy for {algorithm_class.__name__}")
        return AsymmetricSACPolicy
    return AsymmetricActorCriticPolicy
