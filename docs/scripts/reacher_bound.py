"""The best return a Reacher policy can expect without seeing the target.

Reacher-POMDP's partial view hides the target's position, the joint velocities and the
fingertip-target vector (v4 dims 4-10); the visible dims (cos and sin of the two joint angles)
and the previous actions do not depend on the target, which is drawn at reset and never
touches the arm (its geom has no contacts). So under partial views the fingertip position
p_t is independent of the target T at every step, whatever the policy, and

    E[return] = -sum_t E|p_t - T| - E[control cost] <= -50 * min_p E|p - T|.

This script estimates min_p E|p - T| over the targets Gymnasium's Reacher-v4 draws and prints
the bound beside the thesis's Reacher cells (docs/results.md, "The guided gap").

    .venv/bin/python docs/scripts/reacher_bound.py
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

EPISODE_STEPS = 50  # Reacher's time limit
THESIS_CELLS = {  # table 4.5, Reacher-v2, mean ± se over 50 seeds (thesis_results.csv)
    "COPOS full": (-4.61, 0.04),
    "COPOS partial": (-9.35, 0.05),
    "COPOS-guided (partial)": (-4.69, 0.05),
    "TRPO partial": (-9.34, 0.06),
    "SAC partial": (-11.06, 0.20),
    "SAC-guided (partial)": (-11.58, 0.24),
}


def sample_targets(n: int, seed: int = 0) -> np.ndarray:
    """Targets as Reacher-v4 draws them at reset (observation dims 4 and 5)."""
    env = gym.make("Reacher-v4")
    targets = np.array([env.reset(seed=seed + i)[0][4:6] for i in range(n)])
    env.close()
    return targets


def best_blind_distance(targets: np.ndarray, grid: int = 81) -> tuple[float, np.ndarray]:
    """min over fingertip positions p of mean |p - T| (grid search over [-0.2, 0.2]²)."""
    axis = np.linspace(-0.2, 0.2, grid)
    best, best_p = np.inf, None
    for x in axis:
        for y in axis:
            d = float(np.linalg.norm(targets - (x, y), axis=1).mean())
            if d < best:
                best, best_p = d, np.array([x, y])
    return best, best_p


def main(n: int = 20000) -> None:
    targets = sample_targets(n)
    distance, where = best_blind_distance(targets)
    bound = -EPISODE_STEPS * distance
    print(f"{n} targets: |T| <= {np.linalg.norm(targets, axis=1).max():.3f}, "
          f"mean |T| = {np.linalg.norm(targets, axis=1).mean():.4f}")
    print(f"best blind fingertip position {where.round(3)}: mean distance {distance:.4f}")
    print(f"bound on the expected return of any policy blind to the target: {bound:.2f}")
    for cell, (mean, se) in THESIS_CELLS.items():
        verdict = "above the bound" if mean - 3 * se > bound else "within reach"
        print(f"  thesis {cell:24s} {mean:7.2f} ± {se:.2f}  {verdict}")


if __name__ == "__main__":
    main()
