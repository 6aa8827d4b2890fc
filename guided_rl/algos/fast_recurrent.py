"""RecurrentPPO whose training runs each LSTM over whole sequences (docs/speed.md).

sb3-contrib's ``RecurrentActorCriticPolicy._process_sequence`` steps the LSTM one time step at a
time, and backpropagates through that loop, whenever an episode starts anywhere in a minibatch,
which is nearly always: its rollout buffer cuts sequences at episode starts, so every sequence
that begins an episode carries a start flag at its first step. A start flag at a sequence's
first step only says "begin from zeros", so :class:`FastRecurrentPolicy` zeroes those initial
states and runs the LSTM over the whole padded sequence in one call; starts anywhere else (not
made by sb3-contrib's buffer) still take the step-by-step loop.

What is the same and what is not: forward passes (rollouts, values, log-probabilities) are
bit-identical to sb3-contrib's; gradients agree up to floating-point rounding (the LSTM's
backward sums over time steps in another order, differences about 1e-6 relative), so runs are
not bit-identical after the first update. ``--set baseline_style=sb3`` trains sb3-contrib's own
class.
"""

from __future__ import annotations

from typing import ClassVar

import torch as th
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from stable_baselines3.common.policies import BasePolicy
from torch import nn


class FastRecurrentPolicy(RecurrentActorCriticPolicy):
    """sb3-contrib's ``MlpLstmPolicy`` with one LSTM call per sequence in training."""

    @staticmethod
    def _process_sequence(
        features: th.Tensor,
        lstm_states: tuple[th.Tensor, th.Tensor],
        episode_starts: th.Tensor,
        lstm: nn.LSTM,
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        n_seq = lstm_states[0].shape[1]
        starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)  # (time, sequences)
        if not th.all(starts[1:] == 0.0):  # a start inside a sequence: step by step
            return RecurrentActorCriticPolicy._process_sequence(
                features, lstm_states, episode_starts, lstm
            )
        sequence = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)
        keep = (1.0 - starts[0]).view(1, n_seq, 1)  # a sequence that starts an episode: zeros
        output, states = lstm(sequence, (keep * lstm_states[0], keep * lstm_states[1]))
        return th.flatten(output.transpose(0, 1), start_dim=0, end_dim=1), states


class FastRecurrentPPO(RecurrentPPO):
    """sb3-contrib's RecurrentPPO with :class:`FastRecurrentPolicy` as its ``MlpLstmPolicy``."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **RecurrentPPO.policy_aliases,
        "MlpLstmPolicy": FastRecurrentPolicy,
    }
