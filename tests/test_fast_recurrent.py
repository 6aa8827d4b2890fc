"""FastRecurrentPPO (guided_rl/algos/fast_recurrent.py) against sb3-contrib's RecurrentPPO.

Each test would fail if the whole-sequence LSTM changed a forward pass, reset a state it must
keep (or kept one it must reset), or changed the gradients by more than rounding."""

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

from guided_rl.algos.fast_recurrent import FastRecurrentPolicy
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import build

ROCK = "guided_rl/RockSample-4-4-v0"


def _both(features, states, starts, lstm):
    fast = FastRecurrentPolicy._process_sequence(features, states, starts, lstm)
    loop = RecurrentActorCriticPolicy._process_sequence(features, states, starts, lstm)
    return fast, loop


@pytest.mark.parametrize("starts_at", ["first steps", "nowhere", "inside"])
def test_whole_sequences_give_the_loops_outputs_and_gradients(starts_at):
    th.manual_seed(0)
    lstm = th.nn.LSTM(12, 16)
    n_seq, length = 4, 9
    features = th.randn(n_seq * length, 12, requires_grad=True)
    states = (th.randn(1, n_seq, 16), th.randn(1, n_seq, 16))
    starts = th.zeros(n_seq, length)
    if starts_at == "first steps":  # what sb3-contrib's buffer makes: sequences cut at starts
        starts[[0, 2], 0] = 1.0
    elif starts_at == "inside":  # not made by the buffer: the step-by-step loop again
        starts[1, 4] = 1.0
    (fast, fast_states), (loop, loop_states) = _both(features, states, starts.flatten(), lstm)
    assert th.equal(fast, loop) and all(map(th.equal, fast_states, loop_states))
    grads = []
    for output in (fast, loop):
        lstm.zero_grad()
        features.grad = None
        output.pow(2).sum().backward()
        grads.append([features.grad.clone(), *(p.grad.clone() for p in lstm.parameters())])
    for g_fast, g_loop in zip(*grads, strict=True):
        th.testing.assert_close(g_fast, g_loop, rtol=1e-5, atol=1e-6)


def test_a_reset_sequence_forgets_its_stored_state_and_the_others_keep_theirs():
    th.manual_seed(1)
    lstm = th.nn.LSTM(3, 5)
    features = th.randn(2 * 4, 3)
    starts = th.tensor([[1.0, 0, 0, 0], [0, 0, 0, 0]]).flatten()
    stored = (th.randn(1, 2, 5), th.randn(1, 2, 5))
    zeros = (th.zeros(1, 2, 5), th.zeros(1, 2, 5))
    out, _ = FastRecurrentPolicy._process_sequence(features, stored, starts, lstm)
    from_zeros, _ = FastRecurrentPolicy._process_sequence(features, zeros, th.zeros(8), lstm)
    assert th.equal(out[:4], from_zeros[:4])  # sequence 0 starts an episode: from zeros
    assert not th.allclose(out[4:], from_zeros[4:])  # sequence 1 continues its stored state


def test_fast_recurrent_ppo_collects_sb3_contribs_rollouts_and_trains_alike():
    def first_iteration(style):
        cfg = TrainConfig(
            task=ROCK, algo="recurrentppo", regime="guided", steps=256, n_envs=2, seed=3,
            algo_kwargs={"n_steps": 64, "batch_size": 32, "n_epochs": 2, "baseline_style": style},
        )  # fmt: skip
        venv, model, guidance, *_ = build(cfg)
        model.learn(128, callback=guidance)
        buffer = model.rollout_buffer
        rollout = [buffer.observations, buffer.actions, buffer.values, buffer.log_probs]
        params = th.nn.utils.parameters_to_vector(model.policy.parameters()).detach()
        venv.close()
        return type(model).__name__, [a.copy() for a in rollout], params

    fast_name, fast_rollout, fast_params = first_iteration("fast")
    sb3_name, sb3_rollout, sb3_params = first_iteration("sb3")
    assert (fast_name, sb3_name) == ("FastRecurrentPPO", "RecurrentPPO")
    for mine, theirs in zip(fast_rollout, sb3_rollout, strict=True):
        np.testing.assert_array_equal(mine, theirs)  # the same policy collected the same data
    assert not th.equal(fast_params, th.zeros_like(fast_params))
    th.testing.assert_close(fast_params, sb3_params, rtol=1e-4, atol=1e-6)  # trained alike
