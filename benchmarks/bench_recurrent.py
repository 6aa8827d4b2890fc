"""Training rate of grl's RecurrentPPO (``FastRecurrentPPO``) against sb3-contrib's own class.

Variants: ``fast`` (``FastRecurrentPPO`` on raw observations and rewards), ``baselines`` (the
default: the same class behind ppo2's observation and reward normalisation), and ``lstm`` (the
whole-sequence LSTM alone, the class before the fast buffer).

Baseline (ratio 1.0): sb3-contrib's ``RecurrentPPO`` (``--set baseline_style=sb3``), built by
grl with the same keywords (PPO's table A.2 with an LSTM of 64; PPO's batch of 2048 collected
by ``--n-envs`` environments, 8 as in the methods preset) and the same environments. Each
variant is built once and warmed up by one iteration; rounds alternate over the variants and
the best counts. One torch thread.

    .venv/bin/python benchmarks/bench_recurrent.py [--task RockSample-4-4] [--n-envs 8] [--rounds 2]
"""

from __future__ import annotations

import argparse
import time

import torch as th
from sb3_contrib.common.recurrent.buffers import RecurrentRolloutBuffer

from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import build

# sb3: sb3-contrib's class (the baseline); lstm: FastRecurrentPPO's whole-sequence LSTM alone,
# with sb3-contrib's buffer and Adam parameter by parameter (the class before the fast buffer);
# fast: FastRecurrentPPO as it trains on raw observations and rewards; baselines: the default,
# FastRecurrentPPO behind ppo2's VecNormalize (BaselinesRecurrentPPO)
STYLES = ("sb3", "lstm", "fast", "baselines")
BATCH = 2048  # PPO's (table A.2)


def model_of(task: str, variant: str, n_envs: int):
    style = "fast" if variant == "lstm" else variant  # lstm: fast with the old buffer, Adam
    config = TrainConfig(
        task=f"guided_rl/{task}-v0",
        algo="recurrentppo",
        regime="guided",
        steps=10**8,
        seed=0,
        n_envs=n_envs,
        algo_kwargs={"baseline_style": style, "n_steps": BATCH // n_envs},
    )
    _, model, guidance, _, _ = build(config)
    if variant == "lstm":
        buffer = model.rollout_buffer
        model.rollout_buffer = RecurrentRolloutBuffer.__new__(RecurrentRolloutBuffer)
        model.rollout_buffer.__dict__ = buffer.__dict__
        for group in model.policy.optimizer.param_groups:
            group["foreach"] = None  # PyTorch's CPU default
    return model, guidance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="RockSample-4-4")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    th.set_num_threads(1)
    models = {style: model_of(args.task, style, args.n_envs) for style in STYLES}
    batch = models["sb3"][0].n_steps * args.n_envs
    for model, callback in models.values():
        model.learn(batch, callback=callback)  # warm-up iteration
    best = dict.fromkeys(STYLES, 0.0)
    for _ in range(args.rounds):
        for style, (model, callback) in models.items():
            start = time.perf_counter()
            model.learn(batch, callback=callback, reset_num_timesteps=False)
            best[style] = max(best[style], batch / (time.perf_counter() - start))
    for style in STYLES:
        print(
            f"{args.task} recurrentppo {style:<9} {args.n_envs} envs {best[style]:8.1f} steps/s  "
            f"ratio {best[style] / best['sb3']:.2f}"
        )


if __name__ == "__main__":
    main()
