import numpy as np
import pytest
from sb3_contrib import TRPO
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from guided_rl.guidance.buffer import GuidedReplayBuffer
from guided_rl.guidance.callback import GuidanceCallback, partial_count
from guided_rl.guidance.schedules import LinearSchedule
from guided_rl.wrappers.history import HistoryObservation
from tests.conftest import ToyPOMDP


def venv(n_envs, discrete=True, mode="partial", record=False):
    def make():
        return HistoryObservation(ToyPOMDP(discrete=discrete), mode=mode, record_transitions=record)

    env = DummyVecEnv([make] * n_envs)
    env.seed(0)
    return env


class RecordFlags(BaseCallback):
    """At every rollout end, keep the flag of every sample of every env."""

    def __init__(self, guidance):
        super().__init__()
        self.guidance = guidance
        self.rows = []

    def _on_step(self):
        return True

    def _on_rollout_end(self):
        flags = self.model.rollout_buffer.observations[:, :, 0].copy()  # (n_steps, n_envs)
        self.rows.append((self.guidance.p_full, flags))


def test_partial_count_rounds_half_up():
    assert partial_count(5000, 0.5) == 2500
    assert partial_count(5, 0.5) == 3  # 2.5 -> 3 (Python's round would give 2)
    assert partial_count(100, 1.0) == 0 and partial_count(100, 0.0) == 100


@pytest.mark.parametrize("algo", [PPO, TRPO])
@pytest.mark.parametrize("n_envs", [1, 3])
def test_on_policy_split_per_iteration_and_env(algo, n_envs):
    n_steps = 40
    schedule = LinearSchedule.until(4)  # p_full: 1, .75, .5, .25, 0, 0
    guidance = GuidanceCallback(schedule)
    recorder = RecordFlags(guidance)
    kwargs = dict(n_steps=n_steps, batch_size=40, seed=1, policy_kwargs=dict(net_arch=[8]))
    model = algo("MlpPolicy", venv(n_envs), **kwargs)
    model.learn(6 * n_steps * n_envs, callback=[guidance, recorder])
    assert len(recorder.rows) == 6
    for k, (p_full, flags) in enumerate(recorder.rows):
        assert p_full == pytest.approx(schedule(k))
        n_partial = partial_count(n_steps, p_full)
        for e in range(n_envs):
            # first samples partial, the rest full, exactly (docs/guidance.md, "Mixing")
            expected = np.r_[np.zeros(n_partial), np.ones(n_steps - n_partial)]
            np.testing.assert_array_equal(flags[:, e], expected)


def test_off_policy_share_tracks_p_full_and_transitions_are_consistent():
    steps = 3000
    schedule = LinearSchedule.until(2000)
    guidance = GuidanceCallback(schedule)
    model = SAC(
        "MlpPolicy",
        venv(2, discrete=False, record=True),
        seed=0,
        learning_starts=100,
        train_freq=8,
        gradient_steps=1,
        batch_size=32,
        buffer_size=10_000,
        replay_buffer_class=GuidedReplayBuffer,
        policy_kwargs=dict(net_arch=[8]),
    )
    model.learn(steps, callback=guidance)
    buf = model.replay_buffer
    obs_flags = buf.observations[: buf.pos, :, 0]
    next_flags = buf.next_observations[: buf.pos, :, 0]
    np.testing.assert_array_equal(obs_flags, next_flags)  # same mode within a transition
    np.testing.assert_array_equal(obs_flags == 1.0, buf.full_modes[: buf.pos])
    # share of full transitions in windows of steps follows p_full
    for start in range(0, buf.pos - 250, 250):
        k = (start + 125) * 2  # two envs: global step ~ 2x buffer index
        share = obs_flags[start : start + 250].mean()
        assert abs(share - schedule(k)) < 0.12, (start, share, schedule(k))
    assert obs_flags[-200:].max() == 0.0  # p_full reached 0 at step 2000


def test_sample_time_mixing_renders_minibatches_with_current_p_full():
    model = SAC(
        "MlpPolicy",
        venv(1, discrete=False, mode="full", record=True),
        seed=0,
        learning_starts=10_000,
        buffer_size=2000,
        replay_buffer_class=GuidedReplayBuffer,
        replay_buffer_kwargs={"mixing": "sample"},
        policy_kwargs=dict(net_arch=[8]),
    )
    guidance = GuidanceCallback(LinearSchedule(0.0))  # p_full stays 1 while collecting
    model.learn(1000, callback=guidance)
    buf = model.replay_buffer
    for p in (0.0, 0.3, 1.0):
        buf.p_full = p
        batch = buf.sample(4000)
        obs_flag = batch.observations[:, 0].numpy()
        np.testing.assert_array_equal(obs_flag, batch.next_observations[:, 0].numpy())
        assert abs(obs_flag.mean() - p) < 0.03


def test_guidance_errors():
    from gymnasium.wrappers import TimeLimit  # noqa: F401

    plain = DummyVecEnv([lambda: ToyPOMDP()])
    model = PPO("MlpPolicy", plain, n_steps=16, batch_size=16)
    with pytest.raises(ValueError, match="HistoryObservation"):
        model.learn(32, callback=GuidanceCallback(LinearSchedule(0.1)))
    sac = SAC("MlpPolicy", venv(1, discrete=False), learning_starts=10)
    with pytest.raises(ValueError, match="GuidedReplayBuffer"):
        sac.learn(20, callback=GuidanceCallback(LinearSchedule(0.1)))
    with pytest.raises(ValueError, match='info\\["grl_transition"\\]'):
        buf = GuidedReplayBuffer(10, sac.observation_space, sac.action_space)
        buf.add(
            np.zeros((1, 20)), np.zeros((1, 20)), np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{}]
        )
