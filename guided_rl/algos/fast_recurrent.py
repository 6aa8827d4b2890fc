"""RecurrentPPO whose training runs each LSTM over whole sequences (docs/speed.md).

sb3-contrib's ``RecurrentActorCriticPolicy._process_sequence`` steps the LSTM one time step at a
time, and backpropagates through that loop, whenever an episode starts anywhere in a minibatch,
which is nearly always: its rollout buffer cuts sequences at episode starts, so every sequence
that begins an episode carries a start flag at its first step. A start flag at a sequence's
first step only says "begin from zeros", so :class:`FastRecurrentPolicy` zeroes those initial
states and runs the LSTM over the whole padded sequence in one call; starts anywhere else (not
made by sb3-contrib's buffer) still take the step-by-step loop.

Two more costs of a minibatch go, bit for bit: :class:`FastRecurrentRolloutBuffer` pads a
minibatch's sequences with one index operation per array instead of one tensor per sequence,
and Adam steps all parameters in one call (``foreach=True``).

What is the same and what is not: forward passes (rollouts, values, log-probabilities) are
bit-identical to sb3-contrib's; gradients agree up to floating-point rounding (the LSTM's
backward sums over time steps in another order, differences about 1e-6 relative), so runs are
not bit-identical after the first update. ``--set baseline_style=sb3`` trains sb3-contrib's own
class.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentRolloutBuffer
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from sb3_contrib.common.recurrent.type_aliases import RecurrentRolloutBufferSamples, RNNStates
from stable_baselines3.common.policies import BasePolicy
from torch import nn

from guided_rl.algos.optim import with_foreach_adam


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


class _Sequences:
    """Where a minibatch's rows go when sb3-contrib cuts them into zero-padded sequences: a
    sequence starts at the minibatch's first row, at an episode start and where the rows change
    environment, and runs to the next start."""

    def __init__(self, batch_inds: np.ndarray, starts_flag: np.ndarray) -> None:
        flags = starts_flag.flatten().astype(bool)
        flags[0] = True
        self.starts = np.flatnonzero(flags)
        lengths = np.diff(np.append(self.starts, len(batch_inds)))
        self.length = int(lengths.max())
        offsets = np.arange(self.length)
        self.filled = offsets[None, :] < lengths[:, None]  # (sequences, length)
        self.rows = batch_inds[(self.starts[:, None] + offsets[None, :])[self.filled]]
        self.first_rows = batch_inds[self.starts]

    def pad(self, array: np.ndarray) -> np.ndarray:
        """``array``'s rows of this minibatch as ``(sequences, length, *shape)``, zeros after
        each sequence's end (sb3-contrib's ``pad``)."""
        out = np.zeros((len(self.starts), self.length, *array.shape[1:]), dtype=array.dtype)
        out[self.filled] = array[self.rows]
        return out


class FastRecurrentRolloutBuffer(RecurrentRolloutBuffer):
    """sb3-contrib's ``RecurrentRolloutBuffer`` whose minibatches are padded with one index
    operation per array: the same tensors, bit for bit, as its one tensor per sequence."""

    def _get_samples(
        self, batch_inds: np.ndarray, env_change: np.ndarray, env: Any = None
    ) -> RecurrentRolloutBufferSamples:
        cut = _Sequences(
            batch_inds, np.logical_or(self.episode_starts[batch_inds], env_change[batch_inds])
        )
        self.seq_start_indices = cut.starts
        n_rows = len(cut.starts) * cut.length

        def padded(array: np.ndarray) -> th.Tensor:
            return th.as_tensor(cut.pad(array), device=self.device)

        def initial(states: np.ndarray) -> th.Tensor:  # (rows, layers, dim) -> (layers, seq, dim)
            return th.as_tensor(
                states[cut.first_rows].swapaxes(0, 1), device=self.device
            ).contiguous()

        return RecurrentRolloutBufferSamples(
            observations=padded(self.observations).reshape((n_rows, *self.obs_shape)),
            actions=padded(self.actions).reshape((n_rows, *self.actions.shape[1:])),
            old_values=padded(self.values).flatten(),
            old_log_prob=padded(self.log_probs).flatten(),
            advantages=padded(self.advantages).flatten(),
            returns=padded(self.returns).flatten(),
            lstm_states=RNNStates(
                (initial(self.hidden_states_pi), initial(self.cell_states_pi)),
                (initial(self.hidden_states_vf), initial(self.cell_states_vf)),
            ),
            episode_starts=padded(self.episode_starts).flatten(),
            mask=th.as_tensor(
                cut.filled.astype(self.returns.dtype).reshape(-1), device=self.device
            ),
        )


class FastRecurrentPPO(RecurrentPPO):
    """sb3-contrib's RecurrentPPO with :class:`FastRecurrentPolicy` as its ``MlpLstmPolicy``,
    :class:`FastRecurrentRolloutBuffer` and Adam over all parameters in one call."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **RecurrentPPO.policy_aliases,
        "MlpLstmPolicy": FastRecurrentPolicy,
    }

    def __init__(self, *args: Any, policy_kwargs: dict[str, Any] | None = None, **kwargs: Any):
        super().__init__(*args, policy_kwargs=with_foreach_adam(policy_kwargs or {}), **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if type(self.rollout_buffer) is RecurrentRolloutBuffer:  # not a dict observation's
            self.rollout_buffer = FastRecurrentRolloutBuffer(
                self.n_steps,
                self.observation_space,
                self.action_space,
                self.rollout_buffer.hidden_state_shape,
                self.device,
                gamma=self.gamma,
                gae_lambda=self.gae_lambda,
                n_envs=self.n_envs,
            )
