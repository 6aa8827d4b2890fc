"""Side-by-side calibration of COPOS against sb3-contrib TRPO (docs/copos_reference.md §9
items 15-16).

Same networks (2x32 tanh), seeds and budget; TRPO configured as the thesis's baseline
(docs/copos_reference.md §8.5).
Prints one JSON line per run with the mean return of the last 40 episodes.

    python benchmarks/calibrate_copos.py --env CartPole-v1 --steps 150000 --n-steps 2048 --seeds 0 1 2
    python benchmarks/calibrate_copos.py --env Pendulum-v1 --steps 300000 --n-steps 2000 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from guided_rl import COPOS
from guided_rl.experiments.algorithms import table_a4_trpo


def make_model(algo: str, env, n_steps: int, seed: int, mode: str, entropy_bound="thesis"):
    if algo == "copos":
        return COPOS(
            "MlpPolicy", env, n_steps=n_steps, seed=seed, mode=mode, entropy_bound=entropy_bound
        )
    return table_a4_trpo(env, n_steps, seed)


def run(
    env_id: str,
    algo: str,
    steps: int,
    n_steps: int,
    seed: int,
    mode: str,
    last: int = 40,
    entropy_bound="thesis",
) -> dict:
    th.set_num_threads(1)
    env = make_vec_env(env_id, n_envs=1, seed=seed)
    model = make_model(algo, env, n_steps, seed, mode, entropy_bound)
    t0 = time.time()
    model.learn(steps)
    returns = env.envs[0].get_episode_rewards()  # Monitor
    out = {
        "env": env_id,
        "algo": algo,
        "mode": mode if algo == "copos" else None,
        "seed": seed,
        "steps": steps,
        "n_steps": n_steps,
        "last40": float(np.mean(returns[-last:])),
        "first40": float(np.mean(returns[:last])),
        "episodes": len(returns),
        "seconds": round(time.time() - t0, 1),
    }
    if algo == "copos":
        out["entropy_bound"] = entropy_bound
        out["final_entropy"] = model.last_train_info.get("entropy_after")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--steps", type=int, default=150_000)
    parser.add_argument("--n-steps", type=int, default=2048)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--algos", nargs="+", default=["copos", "trpo"])
    parser.add_argument("--mode", default="faithful", choices=["faithful", "safe"])
    parser.add_argument(
        "--entropy-bound",
        default="thesis",
        help="COPOS entropy bound: 'thesis' (default), 'auto', 'none' (off) or a float",
    )
    args = parser.parse_args()
    eb = args.entropy_bound
    entropy_bound = None if eb == "none" else eb if eb in ("thesis", "auto") else float(eb)
    for seed in args.seeds:
        for algo in args.algos:
            out = run(
                args.env,
                algo,
                args.steps,
                args.n_steps,
                seed,
                args.mode,
                entropy_bound=entropy_bound,
            )
            print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
