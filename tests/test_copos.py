"""Integration tests of the COPOS algorithm (docs/copos_reference.md §9 items 10-14 and the SB3
contract). "item n" below is §9 item n there."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from guided_rl import COPOS
from guided_rl.algos.copos import CompatiblePolicy, MlpPolicy

EPS = 0.01
SMALL = dict(net_arch=[8, 8])


class Recorder(BaseCallback):
    """Keeps ``model.last_train_info`` of every iteration."""

    def __init__(self):
        super().__init__()
        self.infos: list[dict] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.model.last_train_info:
            self.infos.append(dict(self.model.last_train_info))

    def _on_training_end(self) -> None:
        self.infos.append(dict(self.model.last_train_info))


class OneStateBandit(gym.Env):
    """One state (obs = 1), episodes of one step. Discrete: r = q[a]; Box: r = −(a − 1)²."""

    def __init__(self, discrete: bool = True):
        self.discrete = discrete
        self.observation_space = spaces.Box(0.0, 2.0, shape=(1,), dtype=np.float32)
        self.action_space = (
            spaces.Discrete(5) if discrete else spaces.Box(-10, 10, shape=(1,), dtype=np.float32)
        )
        self.q = np.array([1.0, 0.5, 0.0, 0.0, 0.0])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.ones(1, dtype=np.float32), {}

    def step(self, action):
        r = (
            float(self.q[int(action)])
            if self.discrete
            else float(-((np.asarray(action).reshape(-1)[0] - 1.0) ** 2))
        )
        return np.ones(1, dtype=np.float32), r, True, False, {}


class MultiDiscreteEnv(OneStateBandit):
    def __init__(self):
        super().__init__()
        self.action_space = spaces.MultiDiscrete([2, 2])


# --------------------------------------------------------------------------- API
def test_exports():
    assert MlpPolicy is CompatiblePolicy
    assert COPOS.policy_aliases["MlpPolicy"] is CompatiblePolicy


def test_rejects_unsupported_action_space():
    with pytest.raises(ValueError, match="MultiDiscrete"):
        COPOS("MlpPolicy", MultiDiscreteEnv())


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(mode="fathful"), "mode"),
        (dict(use_sde=True), "gSDE"),
        (dict(entropy_bound="atuo"), "entropy_bound"),
        (dict(entropy_bound=-1.0), "entropy_bound"),
    ],
)
def test_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        COPOS("MlpPolicy", "CartPole-v1", **kwargs)


def test_thesis_defaults():
    m = COPOS("MlpPolicy", "CartPole-v1")
    assert (m.target_kl, m.cg_max_steps, m.cg_damping, m.fisher_subsample) == (0.01, 10, 0.1, 5)
    assert (m.gamma, m.gae_lambda, m.n_critic_updates, m.batch_size, m.learning_rate) == (
        0.99,
        0.98,
        5,
        64,
        1e-3,
    )
    assert (
        m.mode == "faithful" and m.entropy_bound_spec == 0.01 and m.resolved_entropy_bound == 0.01
    )
    assert COPOS("MlpPolicy", "Pendulum-v1").entropy_bound_spec == "auto"
    assert m.policy.net_arch == {"pi": [32, 32], "vf": [32, 32]}


# --------------------------------------------------------------------------- item 10
@pytest.mark.parametrize("n_act", [1, 3])
def test_auto_entropy_bound(n_act):
    env = OneStateBandit(discrete=False)
    env.action_space = spaces.Box(-1, 1, shape=(n_act,), dtype=np.float32)
    m = COPOS("MlpPolicy", env, n_steps=64, policy_kwargs=SMALL, entropy_bound="auto")
    m.learn(64 * 3)
    h0 = n_act * 0.5 * math.log(2 * math.pi * math.e)
    assert m.resolved_entropy_bound == pytest.approx(2 * h0 / (192 // 64), rel=1e-12)
    m.learn(64 * 3 + 1)  # SB3 runs ceil(T / n_steps) iterations (copos_reference pitfall 9)
    assert m.resolved_entropy_bound == pytest.approx(2 * h0 / 4, rel=1e-12)
    m.learn(64, reset_num_timesteps=False)  # a continued run keeps its schedule
    assert m.resolved_entropy_bound == pytest.approx(2 * h0 / 4, rel=1e-12)


# --------------------------------------------------------------------------- SB3 contract
@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
@pytest.mark.parametrize("mode", ["faithful", "safe"])
def test_learn_logs_save_load(env_id, mode, tmp_path):
    m = COPOS("MlpPolicy", env_id, n_steps=128, seed=1, mode=mode, policy_kwargs=SMALL)
    m.set_logger(configure(str(tmp_path), ["csv"]))
    m.learn(256)
    import pandas as pd

    log = pd.read_csv(tmp_path / "progress.csv")
    for key in [
        "kl",
        "entropy_before",
        "entropy_after",
        "eta",
        "omega",
        "dual_success",
        "search_accepted",
        "surrogate_gain",
        "value_loss",
        "mode",
        "entropy_bound",
    ]:
        assert f"train/{key}" in log.columns, key
    assert set(log["train/mode"].dropna()) == {mode}
    assert isinstance(m.last_entropy, float) and math.isfinite(m.last_entropy)
    m.save(tmp_path / "model")
    loaded = COPOS.load(tmp_path / "model")
    assert loaded.mode == mode
    assert th.equal(loaded.policy.obs_count, m.policy.obs_count)
    obs = m.env.observation_space.sample()
    np.testing.assert_allclose(
        loaded.predict(obs, deterministic=True)[0], m.predict(obs, deterministic=True)[0]
    )


def test_same_seed_same_result():
    def run():
        m = COPOS("MlpPolicy", "Pendulum-v1", n_steps=128, seed=3, policy_kwargs=SMALL)
        m.learn(384)
        return m.policy.get_flat_params(), m.last_train_info["eta"]

    (a, ea), (b, eb) = run(), run()
    assert th.equal(a, b) and ea == eb


def test_several_envs():
    env = make_vec_env("CartPole-v1", n_envs=3, seed=0)
    m = COPOS("MlpPolicy", env, n_steps=64, policy_kwargs=SMALL, entropy_bound="auto")
    m.learn(64 * 3 * 2)
    assert m.num_timesteps == 384 and m._n_updates == 2
    # discrete 'auto': 2·H₀/N_iter with H₀ the mean entropy of the first batch (copos_reference §11)
    assert 0 < m.resolved_entropy_bound <= 2 * math.log(2) / 2


# --------------------------------------------------------------------------- item 11
def _bandit_run(entropy_bound, iters=8, seed=0):
    rec = Recorder()
    m = COPOS(
        "MlpPolicy",
        OneStateBandit(),
        n_steps=2000,
        seed=seed,
        entropy_bound=entropy_bound,
        mode="safe",
        policy_kwargs=dict(net_arch=dict(pi=[], vf=[]), obs_filter=False),
    )
    m.learn(2000 * iters, callback=rec)
    return rec.infos, m


def test_sampled_softmax_bandit():
    infos, m = _bandit_run(0.01)
    h = math.log(5)
    assert infos[0]["entropy_before"] == pytest.approx(h, abs=0.02)
    for k, info in enumerate(infos, start=1):
        dh = info["entropy_before"] - info["entropy_after"]
        assert dh <= 0.01 * (1 + 1e-3) + 1e-6
        assert info["kl"] <= 1.5 * EPS
        assert info["entropy_after"] >= infos[0]["entropy_before"] - k * 0.01 * (1 + 1e-3) - 1e-6
    probs = th.softmax(m.policy.head.theta.detach()[0], dim=-1).numpy()
    assert probs @ OneStateBandit().q > 0.4  # J rises from 0.3
    kl_only, _ = _bandit_run(None)
    # the entropy bound is wired
    assert kl_only[-1]["entropy_after"] < infos[-1]["entropy_after"] - 0.05


# --------------------------------------------------------------------------- item 12
def test_gaussian_bandit_entropy_equality():
    rec = Recorder()
    m = COPOS(
        "MlpPolicy",
        OneStateBandit(discrete=False),
        n_steps=2000,
        seed=0,
        entropy_bound=0.01,
        policy_kwargs=dict(net_arch=dict(pi=[], vf=[]), obs_filter=False),
    )
    mean0 = float(m.policy.head.ktprec.detach()[0, 0] / m.policy.head.prec.detach()[0])
    m.learn(2000 * 8, callback=rec)
    for info in rec.infos:
        assert abs(info["entropy_before"] - info["entropy_after"] - 0.01) < 1e-4
        assert info["search_kl"] <= EPS
        # the KL of the applied step (> 0: it once read 0 because π_old's precision aliased ``prec``)
        assert 0 < info["kl"] <= 1.5 * EPS
    mean = float(m.policy.head.ktprec.detach()[0, 0] / m.policy.head.prec.detach()[0])
    assert abs(mean - 1.0) < abs(mean0 - 1.0) - 0.05


# --------------------------------------------------------------------------- item 13
@pytest.mark.parametrize("mode", ["faithful", "safe"])
def test_one_update_on_cartpole(mode):
    m = COPOS("MlpPolicy", "CartPole-v1", n_steps=2048, seed=0, mode=mode)
    m.learn(2048)
    info = m.last_train_info
    for key in ["eta", "omega", "kl", "entropy_after", "surrogate_gain"]:
        assert math.isfinite(info[key]), key
    assert info["eta"] > 0
    assert info["search_accepted"] == 1.0 and info["search_kl"] <= EPS
    if info["kl"] > 1.5 * EPS:
        warnings.warn(f"final COPOS update has KL {info['kl']:.4f} > 1.5 eps", stacklevel=2)
    assert info["kl"] <= 3 * EPS
    assert info["entropy_before"] - info["entropy_after"] <= 0.01 + 0.005
    assert info["surrogate_gain"] > 0


# --------------------------------------------------------------------------- item 14
def test_pendulum_entropy_schedule_is_linear():
    # β of the 'auto' schedule for a 300k budget at n_steps 2000 (copos_reference §9 item 16);
    # 10 iterations
    beta = 2 * 0.5 * math.log(2 * math.pi * math.e) / 150
    rec = Recorder()
    m = COPOS("MlpPolicy", "Pendulum-v1", n_steps=400, seed=0, entropy_bound=beta)
    m.learn(4000, callback=rec)
    h0 = rec.infos[0]["entropy_before"]
    assert len(rec.infos) == 10
    for k, info in enumerate(rec.infos, start=1):
        assert info["omega"] > -100 + 1e-6  # interior dual solution
        assert info["entropy_after"] == pytest.approx(h0 - k * beta, abs=1e-3)
