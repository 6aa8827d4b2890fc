"""The approx_kl SB3 logged for the update before each of RecurrentPPO's collapse onsets on
RockSample(4,4) (docs/results.md, "RockSample(4,4), RecurrentPPO with the preset's default").

An onset: a rollout whose mean training return is below 0 right after one at the exit's 10,
after 1M steps. Reads each run's SB3 logs (``sb3/from-*/progress.csv``, one per segment of a
resumed run)::

    python docs/results/diagnostics/collapse_onsets.py RUN [RUN ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from guided_rl.experiments.status import sb3_segments


def sb3_log(run: Path) -> pd.DataFrame:
    """A run's SB3 log, its resumed segments joined (a later segment wins a repeated step)."""
    log = pd.concat([pd.read_csv(path) for path in sb3_segments(run)])
    log = log.drop_duplicates("time/total_timesteps", keep="last")
    return log.sort_values("time/total_timesteps").reset_index(drop=True)


def main() -> None:
    before, steady = [], []
    for run in map(Path, sys.argv[1:]):
        log = sb3_log(run)
        reward, kl = log["rollout/ep_rew_mean"], log["train/approx_kl"]
        late = log["time/total_timesteps"] > 1_000_000
        onset = late & (reward < 0) & (reward.shift(1) >= 9.9)
        before += list(kl.shift(1)[onset])
        steady += list(kl[late & (reward >= 9.9) & (reward.shift(-1) >= 9.9)].dropna())
    before, steady = np.array(before), np.array(steady)
    low, high = np.quantile(before, [0.25, 0.75])
    print(
        f"{len(before)} onsets; approx_kl of the update before: median {np.median(before):.1e}, "
        f"quartiles {low:.1e} {high:.1e}, below 1e-3: {(before < 1e-3).sum()}, "
        f"below 1e-2: {(before < 1e-2).sum()}"
    )
    print(
        f"{len(steady)} updates at the exit with the next at it too: below 1e-3: "
        f"{(steady < 1e-3).mean():.2f}"
    )


if __name__ == "__main__":
    main()
