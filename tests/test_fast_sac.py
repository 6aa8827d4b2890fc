"""FastSAC changes how SAC's updates are computed, never what: bit-identical to SB3's SAC."""

import numpy as np
import pytest
import torch as th

from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import build

SMALL = {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000}
STEPS = 250


def trained(style):
    config = TrainConfig(
        task="guided_rl/Hopper-POMDP-v0", algo="sac", regime="guided", steps=STEPS, seed=3,
        algo_kwargs={**SMALL, "baseline_style": style},
    )  # fmt: skip
    venv, model, guidance, *_ = build(config)
    model.learn(STEPS, callback=guidance)
    venv.close()
    return model


@pytest.fixture(scope="module")
def pair():
    return trained("fast"), trained("sb3")


def test_fast_sac_is_bit_identical_to_sb3s_sac(pair):
    fast, plain = pair
    assert type(fast).__name__ == "FastSAC" and type(plain).__name__ == "SAC"
    for (name, a), (_, b) in zip(
        fast.policy.state_dict().items(), plain.policy.state_dict().items(), strict=True
    ):
        assert th.equal(a, b), name
    assert th.equal(fast.log_ent_coef, plain.log_ent_coef)
    np.testing.assert_array_equal(
        fast.replay_buffer.observations[:STEPS], plain.replay_buffer.observations[:STEPS]
    )
    assert fast.actor.optimizer.defaults["foreach"] is True


def test_fast_sac_logs_what_sb3_logs(pair):
    fast, plain = pair
    keys = ("train/actor_loss", "train/critic_loss", "train/ent_coef", "train/ent_coef_loss")
    logged = [key for key in keys if key in plain.logger.name_to_value]
    assert logged, "the run must end with its last train() values not yet dumped"
    for key in logged:
        assert fast.logger.name_to_value[key] == plain.logger.name_to_value[key], key
