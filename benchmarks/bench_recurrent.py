"""Training rate of grl's RecurrentPPO (``FastRecurrentPPO``) against sb3-contrib's own class.

Baseline (ratio 1.0): sb3-contrib's ``RecurrentPPO`` (``--set baseline_style=sb3``), built by
grl with the same keywords (PPO's table A.2 with an LSTM of 64, one environment) and the same
environments. Each variant is built once and warmed up by one iteration; rounds alternate over
the variants and the best counts. One torch thread.

    .venv/bin/python benchmarks/bench_recurrent.py [--task RockSample-4-4] [--rounds 2]
"""

from __future__ import annotations

import argparse
import time

import torch as th

from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import build

STYLES = ("sb3", "fast")


def model_of(task: str, style: str):
    config = TrainConfig(
        task=f"guided_rl/{task}-v0",
        algo="recurrentppo",
        regime="guided",
        steps=10**8,
        seed=0,
        algo_kwargs={"baseline_style": style},
    )
    _, model, guidance, _, _ = build(config)
    return model, guidance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="RockSample-4-4")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    th.set_num_threads(1)
    models = {style: model_of(args.task, style) for style in STYLES}
    batch = models["sb3"][0].n_steps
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
            f"{args.task} recurrentppo {style:<5} {best[style]:8.1f} steps/s  "
            f"ratio {best[style] / best['sb3']:.2f}"
        )


if __name__ == "__main__":
    main()
