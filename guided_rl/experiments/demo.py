"""``grl demo``: guided against partial training on RockSample(4,4), two runs side by side."""

from __future__ import annotations

import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from guided_rl.experiments.config import TrainConfig

DEMO_TASK = "guided_rl/RockSample-4-4-v0"


def _run(config: TrainConfig, out: Path) -> dict:
    from guided_rl.experiments.train import train

    if out.exists():
        shutil.rmtree(out)  # the demo always starts afresh
    return train(config, out)


def run_demo(
    steps: int = 150_000, seed: int = 0, out: Path = Path("runs/demo"), algo: str = "copos"
) -> dict[str, dict]:
    """Train ``algo`` guided and partial on RockSample(4,4) in parallel; print both results."""
    configs = {
        regime: TrainConfig(task=DEMO_TASK, algo=algo, regime=regime, steps=steps, seed=seed)
        for regime in ("guided", "partial")
    }
    print(
        f"grl demo: {algo.upper()} on {DEMO_TASK}, {steps} steps per run, seed {seed}, "
        f"guided and partial in parallel -> {out}/",
        flush=True,
    )
    with ProcessPoolExecutor(max_workers=2) as pool:
        futures = {r: pool.submit(_run, c, out / r) for r, c in configs.items()}
        results = {r: f.result() for r, f in futures.items()}
    print(f"\n{'regime':<10}{'last-40 discounted return':>28}{'episodes':>10}{'steps/s':>10}")
    for regime, summary in results.items():
        print(
            f"{regime:<10}{summary['last40_discounted_return']:>28.3f}"
            f"{summary['episodes']:>10}{summary['steps_per_s']:>10}"
        )
    print(
        "\nreference: leaving East at once scores 8.574; thesis at 3M steps (table 4.6): "
        "COPOS-guided 11.83, COPOS 9.95, TRPO 8.57 (partial)"
    )
    return results
