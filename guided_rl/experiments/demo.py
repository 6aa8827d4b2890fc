"""``grl demo``: guided against partial training on RockSample(4,4), two runs side by side.

The demo is sized to show the mechanism in a few minutes on a laptop: TRPO with a batch of
1000 steps (the thesis's is 5000) for 80k steps, where both runs learn the policy a partially
observing agent finds first (leave East at once, discounted return 8.574), while the guided run
withdraws the full state on the thesis's schedule. The thesis's advantage of guidance on this
task needs its 3M-step budget (``grl sweep --preset table4.6``).
"""

from __future__ import annotations

import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

from guided_rl.experiments.config import TrainConfig

DEMO_TASK = "guided_rl/RockSample-4-4-v0"
#: a demo batch: 80 iterations in 80k steps (the thesis's 5000 would give 16)
DEMO_BATCH = 1000
LEAVE_AT_ONCE = 8.574
"""RockSample(4,4)'s discounted return of walking East off the grid at once (no rock)."""


def _run(config: TrainConfig, out: Path) -> dict:
    from guided_rl.experiments.train import train

    if out.exists():
        shutil.rmtree(out)  # the demo always starts afresh
    return train(config, out)


def demo_configs(steps: int, seed: int, algo: str) -> dict[str, TrainConfig]:
    """The demo's two runs: ``algo`` guided and partial on RockSample(4,4)."""
    kwargs = {"n_steps": DEMO_BATCH} if algo in ("trpo", "copos", "ppo") else {}
    if algo == "ppo":
        kwargs["batch_size"] = DEMO_BATCH // 10
    return {
        regime: TrainConfig(
            task=DEMO_TASK,
            algo=algo,
            regime=regime,
            steps=steps,
            seed=seed,
            algo_kwargs=dict(kwargs),
            eval_interval=max(steps // 4, 1),
            eval_episodes=10,
        )
        for regime in ("guided", "partial")
    }


def run_demo(
    steps: int = 80_000, seed: int = 0, out: Path = Path("runs/demo"), algo: str = "trpo"
) -> dict[str, dict]:
    """Train ``algo`` guided and partial on RockSample(4,4) in parallel; print what happened."""
    configs = demo_configs(steps, seed, algo)
    print(
        f"grl demo: {algo.upper()} on {DEMO_TASK}, {steps} steps per run (batch {DEMO_BATCH}), "
        f"seed {seed}, guided and partial in parallel -> {out}/",
        flush=True,
    )
    with ProcessPoolExecutor(max_workers=2) as pool:
        futures = {r: pool.submit(_run, c, out / r) for r, c in configs.items()}
        results = {r: f.result() for r, f in futures.items()}
    _print_progress(out)
    print(f"\n{'regime':<10}{'last-40 discounted return':>28}{'test (deterministic)':>22}")
    for regime, summary in results.items():
        test = _last_evaluation(out / regime)
        print(f"{regime:<10}{summary['last40_discounted_return']:>28.3f}{test:>22.3f}")
    print(
        f"\nBoth runs should be near {LEAVE_AT_ONCE}: walking East off the grid at once, the "
        "first policy an agent\nthat cannot see the rocks' qualities learns. The guided run "
        "trained on full states first\n(p_full above) and is tested, like the partial one, on "
        "the partial view only. The thesis's\nadvantage of guidance here (COPOS-guided 11.83 "
        "against COPOS 9.95, table 4.6) needs 3M steps:\n"
        "  grl sweep --preset table4.6 --task RockSample-4-4 --seeds 5 --workers 2 --out runs/t46\n"
        f"Next: grl eval {out}/guided ; grl record {out}/guided --out guided.gif ; "
        f"grl report {out} --out {out}/report"
    )
    return results


def _print_progress(out: Path) -> None:
    """The guided run's ``p_full`` and both runs' learning curves at a few points."""
    frames = {r: pd.read_csv(out / r / "progress.csv") for r in ("guided", "partial")}
    rows = frames["guided"].iloc[:: max(len(frames["guided"]) // 8, 1)]
    print(f"\n{'step':>8}{'p_full (guided)':>17}{'guided':>10}{'partial':>10}   last-40 discounted")
    for _, row in rows.iterrows():
        step = int(row["step"])
        partial = frames["partial"].loc[frames["partial"]["step"] == step]
        value = partial["last40_discounted_return"].iloc[0] if len(partial) else float("nan")
        print(
            f"{step:>8}{row['p_full']:>17.2f}{row['last40_discounted_return']:>10.2f}{value:>10.2f}"
        )


def _last_evaluation(run: Path) -> float:
    evaluations = pd.read_csv(run / "eval.csv")
    deterministic = evaluations[evaluations["policy"] == "deterministic"]
    return float(deterministic["mean_discounted_return"].iloc[-1])
