"""Where do RecurrentPPO's late collapses on RockSample(4,4) come from? (docs/results.md,
"RockSample(4,4), RecurrentPPO with the preset's default").

Starts from a finished run's ``model.zip`` (weights, Adam state, observation filter and
reward normaliser, all saved by SB3) whose policy sits at the exit, and goes on for
``--updates`` batches of the run's own size (8 envs x 256 steps), counting the episodes that
end at -100 (a bump off the grid or a sample of an empty cell). Four arms:

- ``filter-updated``: the policy plays as in training (sampled actions) and each batch is
  added to the observation filter, as training does after its epochs; no gradient step.
- ``filter-frozen``: the same with the filter left as it is.
- ``train-normalised``: training goes on as the preset trains (per-minibatch advantage
  normalisation, sb3-contrib's default).
- ``train-raw``: training goes on with ``normalize_advantage=False``, nothing else changed.

Usage (run folders from ``grl sweep --preset methods --task RockSample-4-4 --algo
recurrentppo``)::

    python docs/results/diagnostics/collapse_replay.py RUN ARM [--updates 300] [--replay 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from guided_rl.algos.baselines import update_obs_filters
from guided_rl.experiments.loading import load
from guided_rl.experiments.train import build

ARMS = ("filter-updated", "filter-frozen", "train-normalised", "train-raw")
CRASH = -99.0  # an episode return at or below this ended at -100


def crash_row(returns: list[float]) -> tuple[int, int]:
    """``(episodes, crashed)`` of one batch's finished episodes."""
    return len(returns), int(np.sum(np.array(returns) <= CRASH))


def play_without_updates(run: Path, update_filter: bool, updates: int, replay: int) -> list:
    """``(episodes, crashed)`` per batch of a policy that plays as in training, no gradient."""
    loaded = load(run)
    model, n_envs = loaded.model, loaded.config.n_envs
    n_steps = model.n_steps
    th.manual_seed(replay)
    venv = DummyVecEnv([lambda: loaded.make_env("partial") for _ in range(n_envs)])
    venv.seed(loaded.config.seed + 100 + replay)
    obs, state, starts = venv.reset(), None, np.ones(n_envs, bool)
    rows = []
    for _ in range(updates):
        batch, returns = [], []
        for _ in range(n_steps):
            batch.append(obs.copy())
            action, state = model.predict(obs, state=state, episode_start=starts)
            obs, _reward, starts, infos = venv.step(action)
            returns += [info["episode"]["r"] for info in infos if "episode" in info]
        rows.append(crash_row(returns))
        if update_filter:
            observations = th.as_tensor(np.concatenate(batch)).reshape(n_steps * n_envs, -1)
            update_obs_filters(model.policy, observations)
    return rows


class CrashCount(BaseCallback):
    """``rows``: ``(episodes, crashed)`` of each rollout of the training it watches."""

    def __init__(self):
        super().__init__()
        self.rows: list[tuple[int, int]] = []
        self._returns: list[float] = []

    def _on_step(self) -> bool:
        self._returns += [i["episode"]["r"] for i in self.locals["infos"] if "episode" in i]
        return True

    def _on_rollout_end(self) -> None:
        self.rows.append(crash_row(self._returns))
        self._returns = []


def train_on(run: Path, normalise: bool, updates: int, replay: int) -> list:
    """``(episodes, crashed)`` per update of training resumed from the run's ``model.zip``."""
    loaded = load(run)
    venv, *_ = build(loaded.config)
    model = type(loaded.model).load(
        run / "model.zip", env=venv, device="cpu", seed=loaded.config.seed + 100 + replay
    )
    model.normalize_advantage = normalise
    counter = CrashCount()
    model.learn(updates * model.n_steps * model.n_envs, callback=counter, reset_num_timesteps=False)
    return counter.rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("arm", choices=ARMS)
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--replay", type=int, default=0, help="seed offset of the replay")
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.arm.startswith("filter"):
        rows = play_without_updates(
            args.run, args.arm == "filter-updated", args.updates, args.replay
        )
    else:
        rows = train_on(args.run, args.arm == "train-normalised", args.updates, args.replay)
    episodes, crashed = np.array(rows).T
    share = crashed / np.maximum(episodes, 1)
    print(
        f"{args.run} {args.arm} replay {args.replay}: {len(rows)} updates, "
        f"{crashed.sum()} of {episodes.sum()} episodes at -100, "
        f"{(share > 0.25).sum()} updates with more than a quarter at -100 (a collapse), "
        f"{(crashed > 0).sum()} with any, largest share {share.max():.3f}"
    )


if __name__ == "__main__":
    main()
