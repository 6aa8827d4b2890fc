"""How often a uniformly random policy samples a good rock on RockSample(4,4), per layout.

The share of early episodes that meet the +10 of a good rock decides whether COPOS keeps
sampling or settles on the exit policy (docs/results.md, RockSample(4,4) calibration). The
thesis's layouts are unknown; this compares the classic layout that grl runs with random
layouts whose start lies in column 0, as the thesis's exit values require.

    .venv/bin/python docs/scripts/rocksample_layouts.py
"""

from __future__ import annotations

import numpy as np

from guided_rl.envs.rocksample import CLASSIC_LAYOUTS, RockSampleEnv


def good_rock_share(rocks, start, episodes: int, seed: int) -> float:
    """Share of random-policy episodes that sample a good rock (a non-terminal +10)."""
    env = RockSampleEnv(4, 4, rock_positions=rocks, start=start)
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(episodes):
        env.reset(seed=int(rng.integers(1 << 30)))
        while True:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            if reward == 10 and not terminated:
                hits += 1
                break
            if terminated or truncated:
                break
    return hits / episodes


def main(layouts: int = 60, episodes: int = 4000) -> None:
    start, classic = CLASSIC_LAYOUTS[(4, 4)]
    ours = good_rock_share(classic, start, episodes, seed=0)
    print(f"classic layout, start {start}, rocks {classic}: {ours:.2%}")
    rng = np.random.default_rng(1)
    shares, drawn = [], []
    for i in range(layouts):
        begin = (0, int(rng.integers(4)))
        cells = [(x, y) for x in range(4) for y in range(4) if (x, y) != begin]
        rocks = tuple(cells[j] for j in rng.choice(len(cells), 4, replace=False))
        shares.append(good_rock_share(rocks, begin, episodes, seed=i + 1))
        drawn.append((begin, rocks))
    shares = np.array(shares)
    q = np.quantile(shares, [0.0, 0.25, 0.5, 0.75, 1.0])
    print(
        f"{layouts} random layouts, start in column 0: min {q[0]:.2%}, quartiles {q[1]:.2%} / "
        f"{q[2]:.2%} / {q[3]:.2%}, max {q[4]:.2%}; below the classic layout: "
        f"{(shares < ours).mean():.0%}"
    )
    begin, rocks = drawn[int(np.argmax(shares))]
    print(f"most sampled: start {begin}, rocks {rocks}")


if __name__ == "__main__":
    main()
