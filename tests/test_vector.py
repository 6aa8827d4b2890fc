"""``SharedInfoVecEnv`` (no deep copy of ``info`` per step) trains bit-identically to SB3's
``DummyVecEnv`` and hands out infos that no later step changes."""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import build, make_env
from guided_rl.wrappers.vector import SharedInfoVecEnv


def _trained_params(vec_cls, monkeypatch, algo: str, task: str) -> tuple[np.ndarray, np.ndarray]:
    monkeypatch.setattr("guided_rl.experiments.train.SharedInfoVecEnv", vec_cls)
    config = TrainConfig(
        task=task,
        algo=algo,
        regime="guided",
        steps=1200,
        seed=4,
        n_envs=3,
        algo_kwargs={"n_steps": 100},
    )
    venv, model, guidance, _, _ = build(config)
    assert type(venv) is vec_cls
    model.learn(config.steps, callback=[guidance])
    params = th.cat([p.detach().ravel() for p in model.policy.parameters()]).numpy()
    return params, np.asarray(model._last_obs)


def test_training_is_bit_identical_to_dummy_vec_env(monkeypatch):
    for algo, task in (
        ("copos", "guided_rl/RockSample-4-4-v0"),
        ("trpo", "guided_rl/Hopper-POMDP-v0"),
    ):
        fast = _trained_params(SharedInfoVecEnv, monkeypatch, algo, task)
        reference = _trained_params(DummyVecEnv, monkeypatch, algo, task)
        np.testing.assert_array_equal(fast[0], reference[0])
        np.testing.assert_array_equal(fast[1], reference[1])


def test_returned_infos_do_not_change_afterwards():
    config = TrainConfig(task="guided_rl/RockSample-4-4-v0", algo="trpo", regime="full", seed=0)
    venv = SharedInfoVecEnv([lambda: make_env(config, "full")] * 2)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    kept = []
    for _ in range(60):
        _, _, _, infos = venv.step(rng.integers(0, venv.action_space.n, size=2))
        kept.append(
            [
                {
                    k: np.array(v, copy=True) if isinstance(v, np.ndarray) else v
                    for k, v in info.items()
                }
                for info in infos
            ]
        )
        kept[-1] = (infos, kept[-1])
    for infos, snapshot in kept:  # every dict and array is as it was when it was returned
        for info, copy in zip(infos, snapshot, strict=True):
            assert info.keys() == copy.keys()
            for key, value in copy.items():
                if isinstance(value, np.ndarray):
                    np.testing.assert_array_equal(info[key], value)
    assert any("terminal_observation" in info for infos, _ in kept for info in infos)
