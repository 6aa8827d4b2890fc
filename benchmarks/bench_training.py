"""Training rate of grl's on-policy paths against the bare libraries, in the same process.

Baseline (ratio 1.0): **bare sb3-contrib TRPO** with grl's keywords for the task (batch,
discount, networks, ``baseline_style=sb3``), built the way a user of the libraries would build
it: ``DummyVecEnv`` of ``Monitor(HistoryObservation(gym.make(task)))``, 5 environments.
Every other column is grl's own ``build(config)``: TRPO partial and guided (the thesis's
baselines-style TRPO), COPOS partial and guided, PPO partial. The ``env`` column is the task
with its 5-frame history stepped with random actions (the ceiling for any learner).

Each variant is built once, warmed up by one iteration, then timed for ``--iterations``
iterations per round; rounds alternate over the variants so that machine noise hits them
alike, and the best round counts. One torch thread. Issue 9 asks for: grl TRPO ≥ 1.5x bare
on Hopper-POMDP, ≥ 2x on LunarLander-POMDP, ≥ 3x on RockSample(4,4); COPOS within 10% of
grl's TRPO; guided ≥ 0.97x partial.

    .venv/bin/python benchmarks/bench_training.py [--task RockSample-4-4] [--iterations 2]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch as th
from bench_history import steps_per_second  # the same stepping loop (run from benchmarks/)
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import guided_rl  # noqa: F401
from guided_rl.experiments.algorithms import algorithm_kwargs
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.tasks import task_defaults
from guided_rl.experiments.train import build
from guided_rl.wrappers.history import HistoryObservation

# task -> n_steps per environment (5 environments: the presets' batches)
TASKS = {
    "Hopper-POMDP": 400,
    "RockSample-4-4": 1000,
    "LunarLander-POMDP": 1000,
}
N_ENVS = 5
GRL_VARIANTS = (
    ("trpo", "partial"),
    ("trpo", "guided"),
    ("copos", "partial"),
    ("copos", "guided"),
    ("ppo", "partial"),
)


def task_id(name: str) -> str:
    return f"guided_rl/{name}-v0"


def env_rate(task: str, steps: int) -> float:
    """Steps/s of the task with its history, random actions (no learner)."""
    env = HistoryObservation(gym.make(task), mode="partial")
    env.action_space.seed(0)
    return steps_per_second(env, np.array([env.action_space.sample() for _ in range(steps)]))


def bare_trpo(task: str, n_steps: int):
    """sb3-contrib TRPO on the plain library stack, with grl's keywords for the task."""
    probe = gym.make(task)
    cls, kwargs = algorithm_kwargs(
        "trpo",
        task_defaults(task),
        isinstance(probe.action_space, gym.spaces.Discrete),
        {"baseline_style": "sb3", "n_steps": n_steps},
    )
    venv = DummyVecEnv([lambda: Monitor(HistoryObservation(gym.make(task)))] * N_ENVS)
    venv.seed(0)
    return cls("MlpPolicy", venv, seed=0, device="cpu", **kwargs), None


def grl_model(task: str, n_steps: int, algo: str, regime: str, iterations: int):
    """grl's own build of a run; the guidance schedule spans the whole benchmark."""
    config = TrainConfig(
        task=task,
        algo=algo,
        regime=regime,
        steps=n_steps * N_ENVS * iterations,
        seed=0,
        n_envs=N_ENVS,
        algo_kwargs={"n_steps": n_steps},
    )
    _, model, guidance, _, _ = build(config)
    return model, guidance


def timed_learn(model, callback, steps: int) -> float:
    start = time.perf_counter()
    model.learn(steps, callback=callback, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", action="append", dest="tasks", choices=sorted(TASKS))
    parser.add_argument("--iterations", type=int, default=2, help="iterations per timed round")
    parser.add_argument("--rounds", type=int, default=2, help="best of N, alternating")
    args = parser.parse_args()
    th.set_num_threads(1)
    names = ["bare TRPO"] + [f"{a} {r}" for a, r in GRL_VARIANTS]
    print(f"{'task':<20}{'env':>8}" + "".join(f"{n:>15}" for n in names))
    for name in args.tasks or TASKS:
        task, n_steps = task_id(name), TASKS[name]
        batch = n_steps * N_ENVS
        total_iterations = 1 + args.rounds * args.iterations
        models = {"bare TRPO": bare_trpo(task, n_steps)}
        for algo, regime in GRL_VARIANTS:
            models[f"{algo} {regime}"] = grl_model(task, n_steps, algo, regime, total_iterations)
        for model, callback in models.values():  # warm-up iteration (first-call costs)
            model.learn(batch, callback=callback)
        best = dict.fromkeys(models, 0.0)
        for _ in range(args.rounds):
            for key, (model, callback) in models.items():
                best[key] = max(best[key], timed_learn(model, callback, batch * args.iterations))
        env = env_rate(task, 5000)
        bare = best["bare TRPO"]
        print(f"{name:<20}{env:>8.0f}" + "".join(f"{best[n]:>15.0f}" for n in names))
        ratios = {n: best[n] / bare for n in names}
        print(f"{'  ratio to bare':<28}" + "".join(f"{ratios[n]:>15.2f}" for n in names))
        print(
            f"  COPOS/TRPO partial {best['copos partial'] / best['trpo partial']:.2f}, "
            f"guided/partial TRPO {best['trpo guided'] / best['trpo partial']:.2f}, "
            f"COPOS {best['copos guided'] / best['copos partial']:.2f}"
        )


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
