"""TRPO and PPO as the thesis ran them (guided_rl.algos.baselines, docs/baselines.md)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

from guided_rl.algos.baselines import (
    BaselinesPPO,
    BaselinesRecurrentPPO,
    BaselinesTRPO,
    RunningObsFilter,
    ppo2_value_loss,
)
from guided_rl.algos.fast_recurrent import FastRecurrentPPO
from guided_rl.experiments.algorithms import algorithm_kwargs, table_a4_trpo
from guided_rl.experiments.logging import RunLogger
from guided_rl.experiments.tasks import task_defaults


class LinearReward(gym.Env):
    """3-dim actions, reward −|a − target|², observations far from 0 (the filter matters)."""

    include_flag = False  # what RunLogger asks of a task's history wrapper

    def __init__(self, reward_scale: float = 1.0):
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.reward_scale = reward_scale
        self.t = 0

    def _obs(self):
        return (50.0 + 10.0 * self.np_random.standard_normal(4)).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        reward = -float(np.sum((np.asarray(action) - 0.5) ** 2)) * self.reward_scale
        return self._obs(), reward, False, self.t >= 20, {}


def test_filter_statistics_and_clip():
    space = spaces.Box(-np.inf, np.inf, shape=(2,))
    filt = RunningObsFilter(space, clip=5.0, var_floor=1e-2, count0=1e-2)
    x = th.tensor(np.random.default_rng(0).normal([3.0, -1.0], [2.0, 0.001], size=(5000, 2)))
    filt.update(x)
    n = 5000 + 1e-2
    assert th.allclose(filt.mean, x.sum(0) / n)
    assert filt.std[0] == pytest.approx(2.0, rel=0.05)
    assert float(filt.std[1]) == pytest.approx(0.1)  # the floor sqrt(1e-2)
    z = filt(th.tensor([[1000.0, 0.0]], dtype=th.float32))
    assert float(z[0, 0]) == 5.0 and float(z[0, 1]) == pytest.approx(5.0)  # clipped


def test_trpo_filter_updates_once_per_iteration_before_the_step():
    model = BaselinesTRPO("MlpPolicy", LinearReward(), n_steps=200, seed=0)
    model.learn(600)
    filt = model.policy.features_extractor
    assert isinstance(filt, RunningObsFilter)
    assert float(filt.obs_count) == pytest.approx(1e-2 + 3 * 200)
    assert filt.mean.numpy() == pytest.approx(np.full(4, 50.0), abs=2.0)
    assert model.policy.features_extractor is model.policy.pi_features_extractor  # critic too


def test_an_unshared_critic_filter_follows_the_same_statistics():
    """With share_features_extractor=False the critic has its own filter: it must be updated
    like the actor's, not stay at its initial statistics."""
    model = BaselinesTRPO(
        "MlpPolicy", LinearReward(), n_steps=200, seed=0,
        policy_kwargs=dict(share_features_extractor=False),
    )  # fmt: skip
    model.learn(600)
    actor, critic = model.policy.pi_features_extractor, model.policy.vf_features_extractor
    assert actor is not critic and isinstance(critic, RunningObsFilter)
    assert float(critic.obs_count) == float(actor.obs_count) == pytest.approx(1e-2 + 3 * 200)
    np.testing.assert_array_equal(critic.mean.numpy(), actor.mean.numpy())


def _applied_kl(model, init: list[th.Tensor]) -> float:
    """KL(π_init‖π_now), summed over action dims, averaged over the last batch (current filter)."""
    obs = th.as_tensor(model.rollout_buffer.observations).reshape(-1, 4)
    params = model._actor_params()
    now = [p.detach().clone() for p in params]
    with th.no_grad():
        new = model.policy.get_distribution(obs).distribution
        for p, q in zip(params, init, strict=True):
            p.copy_(q)
        old = model.policy.get_distribution(obs).distribution
        for p, q in zip(params, now, strict=True):
            p.copy_(q)
    return float(th.distributions.kl_divergence(old, new).sum(-1).mean())


def test_trpo_bounds_the_kl_summed_over_action_dimensions():
    """The line search accepts KL ≤ 1.5 ε of the KL *summed* over the 3 action dimensions;
    sb3-contrib's TRPO bounds the mean over dimensions, in effect 3 ε."""
    eps = 0.01
    for seed in range(3):
        model = BaselinesTRPO("MlpPolicy", LinearReward(), n_steps=400, seed=seed, target_kl=eps)
        init = [p.detach().clone() for p in model._actor_params()]
        model.learn(400)
        kl = _applied_kl(model, init)
        assert 0.2 * eps < kl <= 1.5 * eps + 1e-9, (seed, kl)


def test_algorithm_styles_pick_the_class():
    task = task_defaults("guided_rl/Hopper-POMDP-v0")
    assert algorithm_kwargs("trpo", task, False, {})[0] is BaselinesTRPO
    assert algorithm_kwargs("ppo", task, False, {})[0] is BaselinesPPO
    assert algorithm_kwargs("trpo", task, False, {"baseline_style": "sb3"})[0] is TRPO
    assert algorithm_kwargs("ppo", task, False, {"baseline_style": "sb3"})[0] is PPO
    assert algorithm_kwargs("recurrentppo", task, False, {})[0] is BaselinesRecurrentPPO
    fast = algorithm_kwargs("recurrentppo", task, False, {"baseline_style": "fast"})[0]
    assert fast is FastRecurrentPPO
    with pytest.raises(ValueError, match="unknown baseline_style 'sb4'"):
        algorithm_kwargs("trpo", task, False, {"baseline_style": "sb4"})
    with pytest.raises(ValueError, match="copos: baseline_style applies only to"):
        algorithm_kwargs("copos", task, False, {"baseline_style": "sb3"})


def test_the_benchmarks_trpo_is_sb3_contribs_with_table_a4():
    # benchmarks/bench_copos.py and calibrate_copos.py time and score COPOS against this
    # model; the values are table A.4's (docs/copos_reference.md §8.5), written out here.
    model = table_a4_trpo(Monitor(LinearReward()), n_steps=1000, seed=3)
    assert type(model) is TRPO
    expected = dict(
        n_steps=1000, target_kl=0.01, cg_max_steps=10, cg_damping=0.1, gamma=0.99,
        gae_lambda=0.98, n_critic_updates=5, batch_size=64, learning_rate=1e-3,
        line_search_shrinking_factor=0.5, line_search_max_iter=10, seed=3,
    )  # fmt: skip
    assert {key: getattr(model, key) for key in expected} == expected
    layers = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, th.nn.Linear)]
    assert [layer.out_features for layer in layers] == [32, 32]
    assert isinstance(model.policy.mlp_extractor.policy_net[1], th.nn.Tanh)


def test_ppo_scales_rewards_and_logs_them_unscaled():
    model = BaselinesPPO(
        "MlpPolicy", LinearReward(reward_scale=1000.0), n_steps=256, batch_size=64, seed=0
    )
    model.learn(512)
    stored = np.abs(model.rollout_buffer.rewards)
    assert stored.max() <= 10.0  # clipped, scaled by the running return std
    assert stored.mean() < 5.0  # raw rewards are ~ −1000 per step
    assert model.return_rms.count > 512  # updated every step
    assert float(model.policy.features_extractor.obs_count) == pytest.approx(1e-4 + 512)


def test_recurrent_ppo_filters_observations_and_scales_rewards_as_ppo_does():
    model = BaselinesRecurrentPPO(
        "MlpLstmPolicy", LinearReward(reward_scale=1000.0), n_steps=256, batch_size=64,
        n_epochs=1, seed=0,
    )  # fmt: skip
    model.learn(512)
    stored = np.abs(model.rollout_buffer.rewards)
    assert stored.max() <= 10.0 and stored.mean() < 5.0  # raw rewards are ~ −1000 per step
    assert model.return_rms.count > 512
    extractor = model.policy.features_extractor
    assert isinstance(extractor, RunningObsFilter) and extractor.clip == 10.0
    assert float(extractor.obs_count) == pytest.approx(1e-4 + 512)  # after each iteration
    np.testing.assert_allclose(extractor.mean.numpy(), 50.0, atol=2.0)  # observations ~ 50 ± 10
    # what the LSTM reads is the filtered observation
    obs = th.full((1, 4), 50.0)
    expected = ((obs.double() - extractor.mean) / extractor.std).float()
    th.testing.assert_close(extractor(obs), expected)
    raw = FastRecurrentPPO("MlpLstmPolicy", LinearReward(reward_scale=1000.0), n_steps=256, seed=0)
    assert not isinstance(raw.policy.features_extractor, RunningObsFilter)


def test_ppo_learning_rate_schedule_linear_falls_to_zero_over_the_budget():
    # baselines' later ppo2/defaults.py: lr = 3e-4 * f, f from 1 to 0 over the budget.
    model = BaselinesPPO(
        "MlpPolicy", LinearReward(), n_steps=128, batch_size=64, seed=0,
        learning_rate=3e-4, learning_rate_schedule="linear",
    )  # fmt: skip
    model.learn(512)  # 4 iterations; SB3 sets the step size before each update
    # the last update ran with the progress left after its rollout: 1 - 512/512 = 0
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(0.0)
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)
    assert model.lr_schedule(0.25) == pytest.approx(0.75e-4)
    constant = BaselinesPPO("MlpPolicy", LinearReward(), n_steps=128, batch_size=64, seed=0)
    constant.learn(256)
    assert constant.policy.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4)
    with pytest.raises(ValueError, match="learning_rate_schedule must be one of constant, linear"):
        BaselinesPPO("MlpPolicy", LinearReward(), learning_rate_schedule="cosine")


def test_ppo_logs_the_task_rewards_not_the_scaled_ones(tmp_path):
    env = Monitor(LinearReward(reward_scale=1000.0))
    model = BaselinesPPO("MlpPolicy", env, n_steps=256, batch_size=64, seed=0)
    model.learn(512, callback=RunLogger(tmp_path, lambda: 0.0))
    logged = pd.read_csv(tmp_path / "episodes.csv")["return"].to_numpy()
    raw = np.asarray(env.get_episode_rewards())  # Monitor sits below the scaling
    assert len(logged) == len(raw) == 512 // 20
    np.testing.assert_allclose(logged, raw, rtol=1e-5)
    assert logged.max() < -100.0  # about -1000 per step; scaled rewards are within ±10
    assert np.abs(model.rollout_buffer.rewards).max() <= 10.0  # while it trained on scaled ones


def test_ppo2_value_loss_takes_the_larger_of_the_clipped_and_unclipped_errors():
    old = th.tensor([0.0, 0.0, 0.0])
    returns = th.tensor([1.0, 1.0, -1.0])
    values = th.tensor([0.5, 2.0, 0.5])
    # V_clip = (0.2, 0.2, 0.2); errors² unclipped (0.25, 1, 2.25), clipped (0.64, 0.64, 1.44)
    expected = 0.5 * (0.64 + 1.0 + 2.25) / 3
    assert ppo2_value_loss(values, old, returns, 0.2).item() == pytest.approx(expected)
    # With a clip that never binds it is half the squared error.
    assert ppo2_value_loss(values, old, returns, 10.0).item() == pytest.approx(
        0.5 * (0.25 + 1 + 2.25) / 3
    )


class _BeforeTrain(BaseCallback):
    """Keeps copies of the policy (one per replay), the optimiser state and the numpy RNG as
    they were when the rollout ended."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.policies = [copy.deepcopy(self.model.policy) for _ in range(2)]
        self.optimizer_state = copy.deepcopy(self.model.policy.optimizer.state_dict())
        self.rng_state = np.random.get_state()  # the minibatch order comes from it


def _replay_ppo2_epochs(model: BaselinesPPO, before: _BeforeTrain, value_loss) -> th.nn.Module:
    """ppo2's epochs written out from its formulas, on the batch ``model`` trained on."""
    policy = before.policies.pop()
    optimizer = policy.optimizer
    optimizer.load_state_dict(before.optimizer_state)
    np.random.set_state(before.rng_state)
    for _ in range(model.n_epochs):
        for batch in model.rollout_buffer.get(model.batch_size):
            values, log_prob, _ = policy.evaluate_actions(batch.observations, batch.actions)
            adv = batch.advantages
            adv = (adv - adv.mean()) / (adv.std(unbiased=False) + 1e-8)
            ratio = th.exp(log_prob - batch.old_log_prob)
            pg = th.max(-adv * ratio, -adv * th.clamp(ratio, 0.8, 1.2)).mean()
            loss = pg + 0.5 * value_loss(values.flatten(), batch.old_values, batch.returns)
            optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
            optimizer.step()
    return policy


def test_ppo_takes_ppo2s_minibatch_steps():
    model = BaselinesPPO(
        "MlpPolicy",
        LinearReward(reward_scale=30.0),
        n_steps=128,
        batch_size=32,
        n_epochs=4,
        learning_rate=3e-3,
        seed=0,
    )
    before = _BeforeTrain()
    model.learn(128, callback=before)
    trained = th.nn.utils.parameters_to_vector(model.policy.parameters())

    def ppo2(values, old_values, returns):
        clipped = old_values + th.clamp(values - old_values, -0.2, 0.2)
        return 0.5 * th.max((values - returns) ** 2, (clipped - returns) ** 2).mean()

    def sb3(values, old_values, returns):  # SB3's PPO: mean squared error, no clip
        return ((values - returns) ** 2).mean()

    def replayed(value_loss):
        policy = _replay_ppo2_epochs(model, before, value_loss)
        return th.nn.utils.parameters_to_vector(policy.parameters()).detach()

    np.testing.assert_allclose(trained.detach().numpy(), replayed(ppo2).numpy(), atol=1e-6)
    # The test can tell the losses apart: SB3's would have moved the parameters elsewhere.
    assert float(th.abs(replayed(sb3) - trained).max()) > 1e-3


@pytest.mark.parametrize("algo", ["trpo", "ppo"])
def test_saved_model_acts_the_same_after_loading(tmp_path, algo):
    """The filter's statistics travel in model.zip: the loaded model's actions are identical."""
    out = tmp_path / algo
    cmd = [
        sys.executable,
        "-m",
        "guided_rl.cli",
        "train",
        "--task",
        "guided_rl/Hopper-POMDP-v0",
        "--algo",
        algo,
        "--regime",
        "partial",
        "--steps",
        "768",
        "--seed",
        "0",
        "--out",
        str(out),
        "--set",
        "n_steps=256",
        *(["--set", "batch_size=64"] if algo == "ppo" else []),
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    meta = json.loads((out / "config.json").read_text())["_meta"]
    assert meta["baseline_style"] == "baselines"
    cls = {"trpo": BaselinesTRPO, "ppo": BaselinesPPO}[algo]
    assert meta["algorithm_class"] == f"{cls.__module__}:{cls.__qualname__}"
    model = cls.load(out / "model.zip", device="cpu")
    filt = model.policy.features_extractor
    assert float(filt.obs_count) > 512  # trained statistics, not the initial ones
    obs = (
        np.random.default_rng(0)
        .normal(size=(32, *model.observation_space.shape))
        .astype(np.float32)
    )
    first, _ = model.predict(obs, deterministic=True)
    again, _ = cls.load(out / "model.zip", device="cpu").predict(obs, deterministic=True)
    np.testing.assert_array_equal(first, again)
    # ... and the statistics matter: without them the same weights act differently
    with th.no_grad():
        filt.obs_sum.zero_()
        filt.obs_sumsq.fill_(1.0)
        filt.obs_count.fill_(1.0)
    fresh, _ = model.predict(obs, deterministic=True)
    assert not np.array_equal(first, fresh)


def test_terminal_truncation_does_not_bootstrap(tmp_path):
    """With ``truncation="terminal"`` the reward stored at a time-limit cut is the env's own;
    with the default SB3 adds γ·V(last state) to it."""
    from guided_rl.experiments.config import TrainConfig
    from guided_rl.experiments.train import build

    stored = {}
    for truncation in ("bootstrap", "terminal"):
        config = TrainConfig(
            task="guided_rl/RockSample-4-4-v0",
            algo="trpo",
            regime="partial",
            steps=400,
            truncation=truncation,
            algo_kwargs={"n_steps": 400},
            env_kwargs={"max_episode_steps": 5},
        )
        venv, model, *_ = build(config)
        model.learn(400)
        stored[truncation] = model.rollout_buffer.rewards.flatten().copy()
    # RockSample's rewards are whole numbers; a bootstrapped value is not
    assert np.array_equal(stored["terminal"], np.round(stored["terminal"]))
    assert not np.array_equal(stored["bootstrap"], np.round(stored["bootstrap"]))


def test_the_observation_filters_cached_statistics_follow_every_update():
    import torch as th
    from gymnasium import spaces

    from guided_rl.algos.baselines import RunningObsFilter

    space = spaces.Box(-10, 10, (3,))
    f = RunningObsFilter(space)
    x = th.randn(8, 3) * 4

    def uncached(obs):
        return th.clamp((obs.double() - f.mean) / f.std, -f.clip, f.clip).float()

    assert th.equal(f(x), uncached(x))
    f.update(th.randn(50, 3) * 3 + 1)  # in place: the cache must notice
    assert th.equal(f(x), uncached(x))
    other = RunningObsFilter(space)
    other.update(th.randn(20, 3))
    f.load_state_dict(other.state_dict())
    assert th.equal(f(x), uncached(x))
    assert th.equal(f(x), other(x))
