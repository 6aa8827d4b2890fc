"""FastRecurrentPPO (guided_rl/algos/fast_recurrent.py) against sb3-contrib's RecurrentPPO.

Each test would fail if the whole-sequence LSTM changed a forward pass, reset a state it must
keep (or kept one it must reset), or changed the gradients by more than rounding, or if the
fast buffer or the one-call Adam changed an update by a bit."""

import copy

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.recurrent.buffers import RecurrentRolloutBuffer
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

from guided_rl.algos.fast_recurrent import FastRecurrentPolicy, FastRecurrentRolloutBuffer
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


def _one_iteration(n_envs: int = 2, n_steps: int = 64, batch_size: int = 50):
    """A FastRecurrentPPO that has collected and trained one iteration on RockSample, whose
    rollouts hold episode starts inside the buffer."""
    cfg = TrainConfig(
        task=ROCK, algo="recurrentppo", regime="guided", steps=10**6, n_envs=n_envs, seed=4,
        algo_kwargs={"n_steps": n_steps, "batch_size": batch_size, "n_epochs": 2},
    )  # fmt: skip
    venv, model, guidance, *_ = build(cfg)
    model.learn(n_envs * n_steps, callback=guidance)
    venv.close()
    return model


def _as_sb3_contribs(buffer: FastRecurrentRolloutBuffer) -> RecurrentRolloutBuffer:
    """The same buffer contents under sb3-contrib's class (its one tensor per sequence)."""
    theirs = RecurrentRolloutBuffer.__new__(RecurrentRolloutBuffer)
    theirs.__dict__ = dict(buffer.__dict__)
    return theirs


@pytest.mark.parametrize("batch_size", [32, 50])  # 50: sequences cut at a minibatch's edges
def test_the_fast_buffer_pads_the_minibatches_of_sb3_contribs_buffer(batch_size):
    model = _one_iteration()
    mine = model.rollout_buffer
    assert type(mine) is FastRecurrentRolloutBuffer
    assert mine.episode_starts[1:].any()  # episodes start inside the rollout
    theirs = _as_sb3_contribs(mine)
    np.random.seed(0)
    their_batches = list(theirs.get(batch_size))
    np.random.seed(0)
    my_batches = list(mine.get(batch_size))
    assert len(my_batches) == len(their_batches) == -(-128 // batch_size)
    for a, b in zip(my_batches, their_batches, strict=True):
        flat_a = th.utils._pytree.tree_leaves(tuple(a))
        flat_b = th.utils._pytree.tree_leaves(tuple(b))
        for x, y in zip(flat_a, flat_b, strict=True):
            assert x.dtype == y.dtype and x.shape == y.shape and th.equal(x, y)


def test_an_update_with_the_fast_buffer_and_one_adam_call_is_sb3_contribs_bit_for_bit():
    model = _one_iteration()
    assert all(group["foreach"] for group in model.policy.optimizer.param_groups)
    weights = copy.deepcopy(model.policy.state_dict())
    moments = copy.deepcopy(model.policy.optimizer.state_dict())
    fast_buffer = model.rollout_buffer

    def update(buffer, foreach):
        model.policy.load_state_dict(weights)
        model.policy.optimizer.load_state_dict(copy.deepcopy(moments))  # it keeps the tensors
        for group in model.policy.optimizer.param_groups:
            group["foreach"] = foreach
        model.rollout_buffer = buffer
        np.random.seed(1)  # the buffer's split of the rollout
        model.train()
        return th.nn.utils.parameters_to_vector(model.policy.parameters()).detach().clone()

    sb3_like = update(_as_sb3_contribs(fast_buffer), None)  # PyTorch's CPU default: one by one
    fast = update(fast_buffer, True)
    assert not th.equal(sb3_like, th.nn.utils.parameters_to_vector(weights.values()))
    assert th.equal(fast, sb3_like)
