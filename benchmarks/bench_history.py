"""Cost of the history wrapper on the per-step path.

Baseline: the bare task (partial observation + info["full_obs"]) stepped with the same random
actions in the same process. Prints steps/s of both and the ratio (wrapped / bare).

    .venv/bin/python benchmarks/bench_history.py [--steps 20000] [--task ID ...]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import guided_rl  # noqa: F401
from guided_rl.wrappers.history import HistoryObservation

DEFAULT_TASKS = (
    "guided_rl/RockSample-4-4-v0",
    "guided_rl/LunarLander-POMDP-v0",
    "guided_rl/Hopper-POMDP-v0",
)


def steps_per_second(env: gym.Env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--task", action="append", dest="tasks")
    parser.add_argument("--repeats", type=int, default=3, help="best of N, alternating")
    args = parser.parse_args()
    print(
        f"{'task':<36}{'bare steps/s':>14}{'history steps/s':>17}{'mixed+record':>14}"
        f"{'ratio':>8}{'ratio mixed':>13}"
    )
    for task in args.tasks or DEFAULT_TASKS:
        bare = gym.make(task)
        bare.action_space.seed(0)
        actions = np.array([bare.action_space.sample() for _ in range(args.steps)])
        wrapped = HistoryObservation(gym.make(task), mode="partial")
        mixed = HistoryObservation(
            gym.make(task), mode="mixed", p_full=0.5, record_transitions=True
        )
        best = {"bare": 0.0, "history": 0.0, "mixed": 0.0}
        for _ in range(args.repeats):  # alternate so that machine noise hits all alike
            for name, env in (("bare", bare), ("history", wrapped), ("mixed", mixed)):
                best[name] = max(best[name], steps_per_second(env, actions))
        print(
            f"{task:<36}{best['bare']:>14.0f}{best['history']:>17.0f}{best['mixed']:>14.0f}"
            f"{best['history'] / best['bare']:>8.3f}{best['mixed'] / best['bare']:>13.3f}"
        )


if __name__ == "__main__":
    main()
