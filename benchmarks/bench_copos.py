"""Time COPOS against sb3-contrib TRPO on Hopper-POMDP (2000-step batches, 32x32 tanh).

Both run in the same process, one after the other, on ``guided_rl/Hopper-POMDP-v0`` wrapped in
the 5-frame history (``guided_rl.wrappers.history.HistoryObservation``, partial mode; Hopper-v5
directly if that wrapper is missing). Prints steps/s for each and the ratio COPOS / TRPO.

    python benchmarks/bench_copos.py                 # 3 iterations each, about 1-2 minutes
    python benchmarks/bench_copos.py --iterations 10 --mode safe
    python benchmarks/bench_copos.py --env guided_rl/RockSample-4-4-v0 --n-steps 5000   # any Gym id
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import guided_rl  # noqa: F401  (registers the tasks)
from guided_rl import COPOS
from guided_rl.experiments.algorithms import table_a4_trpo


def make_env(seed: int, env_id: str | None = None):
    if env_id is not None:
        return make_vec_env(lambda: gym.make(env_id), n_envs=1, seed=seed), env_id
    try:
        from guided_rl.wrappers.history import HistoryObservation
    except ImportError:  # pragma: no cover - depends on the rest of the library
        print("HistoryObservation not available: timing Hopper-v5 directly")
        return make_vec_env("Hopper-v5", n_envs=1, seed=seed), "Hopper-v5"

    def factory():
        return HistoryObservation(gym.make("guided_rl/Hopper-POMDP-v0"), length=5)

    name = "guided_rl/Hopper-POMDP-v0 + HistoryObservation(5)"
    return make_vec_env(factory, n_envs=1, seed=seed), name


def time_algo(
    algo: str, iterations: int, n_steps: int, seed: int, mode: str, env_id: str | None = None
) -> float:
    env, _ = make_env(seed, env_id)
    if algo == "COPOS":
        # 2x32 tanh by default
        model = COPOS("MlpPolicy", env, n_steps=n_steps, seed=seed, mode=mode)
    else:
        model = table_a4_trpo(env, n_steps, seed)
    start = time.perf_counter()
    model.learn(iterations * n_steps)
    elapsed = time.perf_counter() - start
    env.close()
    return model.num_timesteps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--iterations", type=int, default=3, help="iterations (batches) per algorithm"
    )
    parser.add_argument("--n-steps", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mode", default="faithful", choices=["faithful", "safe"])
    parser.add_argument(
        "--env", default=None, help="Gym id to time instead of Hopper-POMDP + history"
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (1 = fair on a shared machine)"
    )
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    warnings.filterwarnings("ignore", message=".*mini-batch size.*")  # 2000 % 64 != 0 in TRPO
    _, name = make_env(args.seed, args.env)
    print(
        f"env: {name}; n_steps={args.n_steps}; iterations={args.iterations}; torch threads={args.threads}"
    )
    rates = {}
    for algo in ("TRPO", "COPOS"):
        rates[algo] = time_algo(algo, args.iterations, args.n_steps, args.seed, args.mode, args.env)
        label = f"COPOS ({args.mode})" if algo == "COPOS" else "TRPO (sb3-contrib)"
        print(f"{label:>20}: {rates[algo]:8.1f} steps/s")
    print(f"ratio COPOS/TRPO: {rates['COPOS'] / rates['TRPO']:.3f}")


if __name__ == "__main__":
    main()
