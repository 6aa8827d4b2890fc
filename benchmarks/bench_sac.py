"""SAC's training rate and peak memory against bare Stable-Baselines3 SAC, in the same process.

Baseline (ratio 1.0): **bare SB3 SAC** with grl's keywords for the thesis's SAC (table A.3:
256x256 ReLU, batch 256, one gradient step per environment step, lr 3e-4, buffer 5e5), on
``DummyVecEnv([Monitor(HistoryObservation(gym.make(task)))])``, the way a user of the library
would build it. The other rows are grl's own ``build(config)``: SAC partial and guided (the
``fast`` style, :mod:`guided_rl.algos.fast_sac`), and grl with ``baseline_style=sb3``.

Each variant is built once and warmed up past ``learning_starts``; rounds of ``--steps``
environment steps (each with its gradient step) alternate over the variants, and the best
round counts. One torch thread.

``--memory`` instead measures the peak resident memory of one guided SAC run whose 5e5-step
replay buffer is full (every array written, as after 5e5 steps), then 500 training steps; each
measurement runs in a fresh process. Issue 9 asks for SAC >= 2x bare SB3 on Hopper-POMDP and a
peak of at most 1.5 GiB.

    .venv/bin/python benchmarks/bench_sac.py [--steps 300] [--rounds 3]
    .venv/bin/python benchmarks/bench_sac.py --memory
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import gymnasium as gym
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import guided_rl  # noqa: F401
from guided_rl.experiments.algorithms import algorithm_kwargs
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.tasks import task_defaults
from guided_rl.experiments.train import build
from guided_rl.wrappers.history import HistoryObservation

TASK = "guided_rl/Hopper-POMDP-v0"
WARMUP = 300  # learning_starts: the timed rounds are all gradient steps


def bare_sac():
    env = DummyVecEnv([lambda: Monitor(HistoryObservation(gym.make(TASK, version="v4")))])
    _, kwargs = algorithm_kwargs("sac", task_defaults(TASK), False, {"baseline_style": "sb3"})
    kwargs["learning_starts"] = WARMUP
    return SAC("MlpPolicy", env, seed=0, device="cpu", verbose=0, **kwargs), None


def grl_sac(regime: str, style: str | None = None):
    algo_kwargs = {"learning_starts": WARMUP}
    if style:
        algo_kwargs["baseline_style"] = style
    config = TrainConfig(
        task=TASK, algo="sac", regime=regime, steps=10**6, seed=0, env_kwargs={"version": "v4"},
        algo_kwargs=algo_kwargs,
    )  # fmt: skip
    _, model, guidance, *_ = build(config)
    return model, guidance


VARIANTS = {
    "bare SB3 SAC (baseline)": bare_sac,
    "grl SAC partial": lambda: grl_sac("partial"),
    "grl SAC guided": lambda: grl_sac("guided"),
    "grl SAC partial, baseline_style=sb3": lambda: grl_sac("partial", "sb3"),
}


def rates(steps: int, rounds: int) -> dict[str, float]:
    models = {name: make() for name, make in VARIANTS.items()}
    for model, callback in models.values():
        model.learn(WARMUP + 50, callback=callback)
    best = dict.fromkeys(models, 0.0)
    for _ in range(rounds):
        for name, (model, callback) in models.items():
            start = time.perf_counter()
            model.learn(steps, callback=callback, reset_num_timesteps=False)
            best[name] = max(best[name], steps / (time.perf_counter() - start))
    return best


def peak_memory(variant: str) -> float:
    """GiB of peak RSS of one run with a full 5e5 buffer and 500 training steps (this process)."""
    model, callback = VARIANTS[variant]()
    buffer = model.replay_buffer
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        getattr(buffer, name)[...] = 1  # commit every page, as a full buffer has
    model.learn(WARMUP + 500, callback=callback)
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=300, help="steps per timed round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--memory", action="store_true", help="peak memory instead of rates")
    parser.add_argument("--variant", help=argparse.SUPPRESS)  # one memory measurement
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.variant:
        print(json.dumps({"gib": peak_memory(args.variant)}))
        return
    if args.memory:
        base = None
        for name in ("bare SB3 SAC (baseline)", "grl SAC guided"):
            out = subprocess.run(
                [sys.executable, __file__, "--variant", name], capture_output=True, text=True,
                check=True,
            )  # fmt: skip
            gib = json.loads(out.stdout.strip().splitlines()[-1])["gib"]
            base = base or gib
            print(f"{name:<40} peak {gib:.2f} GiB  ({gib / base:.2f}x)")
        return
    best = rates(args.steps, args.rounds)
    base = best["bare SB3 SAC (baseline)"]
    print(f"SAC on {TASK} (v4), steps/s with one gradient step per step, best of {args.rounds}")
    for name, rate in best.items():
        print(f"{name:<40} {rate:8.1f} steps/s  {rate / base:5.2f}x")


if __name__ == "__main__":
    main()
