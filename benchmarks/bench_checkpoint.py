"""Cost of resumability: a run that checkpoints every iteration against one that never does.

Both runs (same config and seed) train in the same process; prints the time per iteration of
each and their ratio.

    .venv/bin/python benchmarks/bench_checkpoint.py [--task ID] [--algo trpo|copos|ppo|sac]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.tasks import task_defaults
from guided_rl.experiments.train import train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="guided_rl/RockSample-4-4-v0")
    parser.add_argument("--algo", default="trpo")
    parser.add_argument("--iterations", type=int, default=6)
    args = parser.parse_args()
    unit = {"sac": 1000, "ppo": 2048}.get(args.algo, task_defaults(args.task).on_policy_batch)
    steps = unit * args.iterations
    common = dict(
        task=args.task,
        algo=args.algo,
        regime="guided",
        steps=steps,
        seed=0,
        eval_interval=10 * steps,
    )
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, interval in (("none", 10 * steps), ("every", unit)):
            start = time.perf_counter()
            train(TrainConfig(**common, checkpoint_interval=interval), Path(tmp) / name)
            times[name] = (time.perf_counter() - start) / args.iterations
    print(f"{args.algo} on {args.task}: {unit} steps per iteration, {args.iterations} iterations")
    print(f"  per iteration, no checkpoint:        {times['none'] * 1e3:9.1f} ms")
    print(
        f"  per iteration, checkpoint each time: {times['every'] * 1e3:9.1f} ms"
        f"  ratio {times['every'] / times['none']:.3f}"
    )


if __name__ == "__main__":
    main()
