"""The DAgger student's fit (``DAgger.train``) against the fit of grl 3bfaf4a, in one process.

Baseline (ratio 1.0): **the per-minibatch fit of grl up to commit 3bfaf4a**, kept below as
:func:`fit_before`: every minibatch concatenated the zeros of the full part onto its rows, ran
them through the input filter, walked the policy's modules for its parameters, and stepped
SB3's single-tensor Adam. The current fit computes the filtered features of the dataset once
per fit and steps Adam over all parameters in one call; it must give the same student, bit for
bit, which this script checks after every round.

Both students are built by ``build(config)`` for a Hopper-POMDP ``distill`` run with the
presets' DAgger keywords, their datasets filled with the same ``--rows`` rows (the preset's
dataset holds up to 200,000), and one fit (10 epochs of minibatches of 256) of each alternates
over ``--rounds`` rounds; the best round counts. One torch thread, process CPU time.

    .venv/bin/python benchmarks/bench_distill.py [--rows 40000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure

from guided_rl.algos.baselines import update_obs_filters
from guided_rl.cli import main as grl
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import build

TASK = "guided_rl/Hopper-POMDP-v0"


def fit_before(model) -> None:
    """``DAgger.train`` as it was up to 3bfaf4a (its logging left out)."""
    model.policy.set_training_mode(True)
    model._update_learning_rate(model.policy.optimizer)
    update_obs_filters(
        model.policy,
        th.as_tensor(model.rollout_buffer.observations).reshape(-1, *model.observation_space.shape),
    )
    data = model.replay_buffer
    n = len(data)
    discrete = isinstance(model.action_space, spaces.Discrete)
    pad = np.zeros((1, model.observation_space.shape[0] - model.actor_size), np.float32)
    for _ in range(model.n_epochs):
        order = np.random.permutation(n)
        for start in range(0, n, model.batch_size):
            idx = order[start : start + model.batch_size]
            obs = np.concatenate([data.observations[idx], np.repeat(pad, len(idx), 0)], 1)
            obs_t = th.as_tensor(obs, device=model.device)
            actions = th.as_tensor(data.actions[idx], device=model.device)
            distribution = model.policy.get_distribution(obs_t)
            log_prob = distribution.log_prob(actions.flatten() if discrete else actions)
            loss = -log_prob.mean()
            model.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(model.policy.parameters(), model.max_grad_norm)
            model.policy.optimizer.step()
            float(loss.detach())


def student(teacher: str, rows: int, single_tensor_adam: bool):
    config = TrainConfig(
        task=TASK, algo="copos", regime="distill", teacher=teacher, steps=10**6, seed=0, n_envs=5
    )
    venv, model, *_ = build(config)
    if single_tensor_adam:  # SB3's default: PyTorch steps CPU parameters one by one
        for group in model.policy.optimizer.param_groups:
            group["foreach"] = None
    data = model.replay_buffer
    rng = np.random.default_rng(0)
    data.observations[:rows] = rng.normal(size=(rows, data.observations.shape[1]))
    data.actions[:rows] = rng.uniform(-1, 1, size=(rows, *data.actions.shape[1:]))
    data.pos = rows
    # filter statistics of a real scale, the same in both students
    obs = th.as_tensor(rng.normal(2.0, 3.0, size=(1000, *model.observation_space.shape)))
    model.policy.features_extractor.update(obs)
    model.set_logger(configure(None, []))
    return venv, model


def timed(fit, model, state) -> float:
    np.random.set_state(state)
    start = time.process_time()
    fit(model)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=40_000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    th.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        teacher = f"{tmp}/teacher"
        argv = ["train", "--task", TASK, "--algo", "copos", "--regime", "full", "--steps", "1000",
                "--set", "n_steps=200", "--no-progress", "--out", teacher]  # fmt: skip
        assert grl(argv) == 0
        _, before = student(teacher, args.rows, single_tensor_adam=True)
        _, now = student(teacher, args.rows, single_tensor_adam=False)
    now.policy.load_state_dict(copy.deepcopy(before.policy.state_dict()))
    state = np.random.get_state()
    best = {"before": np.inf, "now": np.inf}
    for _ in range(args.rounds):
        best["before"] = min(best["before"], timed(fit_before, before, state))
        best["now"] = min(best["now"], timed(lambda m: m.train(), now, state))
        same = all(th.equal(a, b) for a, b in zip(before.policy.state_dict().values(),
                                                   now.policy.state_dict().values()))  # fmt: skip
        assert same, "the two fits gave different students"
    updates = now.n_epochs * -(-args.rows // now.batch_size)
    print(f"{args.rows} rows, {now.n_epochs} epochs of {now.batch_size}: {updates} minibatch "
          f"updates per fit; the two students identical after each of {args.rounds} rounds")  # fmt: skip
    for name, seconds in best.items():
        print(f"  {name:7s} {seconds:7.3f} s per fit  ({best['before'] / seconds:.2f}x)")


if __name__ == "__main__":
    main()
