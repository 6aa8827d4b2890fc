"""Cost of the history wrapper on the per-step path.

Baseline: the bare task (partial observation + info["full_obs"]) stepped with the same random
actions in the same process. Prints steps/s of each variant and its ratio to the bare task:
the partial history, the mixed (guided) history recording transitions, and the asymmetric
critics' input on top of the history (``full_history``, ``history_and_view``).

    .venv/bin/python benchmarks/bench_history.py [--steps 20000] [--task ID ...]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import guided_rl  # noqa: F401
from guided_rl.wrappers.critic import CriticObservation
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


def variants(task: str) -> dict[str, gym.Env]:
    """The bare task (the baseline) and the wrappers on the training path."""
    return {
        "bare": gym.make(task),
        "history": HistoryObservation(gym.make(task), mode="partial"),
        "mixed+record": HistoryObservation(
            gym.make(task), mode="mixed", p_full=0.5, record_transitions=True
        ),
        # the asymmetric critics' input (docs/methods.md): the history plus the critic's extra
        "critic full_history": CriticObservation(
            HistoryObservation(gym.make(task), mode="partial"), extra="full_history"
        ),
        "critic history_and_view": CriticObservation(
            HistoryObservation(gym.make(task), mode="partial"), extra="history_and_view"
        ),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--task", action="append", dest="tasks")
    parser.add_argument("--repeats", type=int, default=3, help="best of N, alternating")
    args = parser.parse_args()
    for task in args.tasks or DEFAULT_TASKS:
        envs = variants(task)
        envs["bare"].action_space.seed(0)
        actions = np.array([envs["bare"].action_space.sample() for _ in range(args.steps)])
        best = dict.fromkeys(envs, 0.0)
        for _ in range(args.repeats):  # alternate so that machine noise hits all alike
            for name, env in envs.items():
                best[name] = max(best[name], steps_per_second(env, actions))
        print(task)
        for name, rate in best.items():
            print(f"  {name:<26}{rate:>10.0f} steps/s{rate / best['bare']:>8.3f}x bare")


if __name__ == "__main__":
    main()
