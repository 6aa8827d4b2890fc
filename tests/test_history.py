import gymnasium as gym
import numpy as np
import pytest

from guided_rl.wrappers.history import HistoryObservation
from tests.conftest import ToyPOMDP


def frames(obs, wrapper):
    return np.asarray(obs).reshape(wrapper.length, wrapper.frame_size)


def test_frame_layout_discrete_newest_first_and_zero_padded():
    env = HistoryObservation(ToyPOMDP(discrete=True), length=5, mode="full")
    obs, info = env.reset(seed=0)
    assert env.frame_size == 1 + 4 + 3
    assert env.observation_space.shape == (5 * 8,)
    f = frames(obs, env)
    assert f[0, 0] == 1.0  # flag of the full frame
    np.testing.assert_array_equal(f[0, 1:5], info["full_obs"][1:5])  # view after the flag
    np.testing.assert_array_equal(f[0, 5:], 0.0)  # no previous action at reset
    np.testing.assert_array_equal(f[1:], 0.0)  # frames before the start, flag included
    obs2, *_, info2 = env.step(2)
    f2 = frames(obs2, env)
    np.testing.assert_array_equal(f2[0, 5:], [0, 0, 1])  # one-hot previous action
    np.testing.assert_array_equal(f2[1], f[0])  # the old frame moved back by one
    assert env.observation_space.contains(obs2)


def test_partial_history_hides_and_flags_zero():
    env = HistoryObservation(ToyPOMDP(discrete=True, hidden=(2,)), mode="partial")
    obs, info = env.reset(seed=1)
    for t in range(11):
        obs, r, term, trunc, info = env.step(t % 3)
        f = frames(obs, env)
        assert np.all(f[:, 0] == 0.0)
        assert np.all(f[:, 1 + 2] == 0.0)  # the hidden dim in every frame
        # both renderings are carried, and they differ only in flag and hidden dims
        full = frames(info["full_obs"], env)
        np.testing.assert_array_equal(np.delete(full, [0, 3], axis=1), np.delete(f, [0, 3], axis=1))


def test_continuous_previous_action_is_clipped_and_action_position_respected():
    env = HistoryObservation(ToyPOMDP(discrete=False), length=2, action_position=1, mode="full")
    env.reset(seed=0)
    obs, *_ = env.step(np.array([3.0, -0.5], np.float32))
    f = frames(obs, env)
    # layout: flag, view[:1], action (2), view[1:]
    np.testing.assert_allclose(f[0, 2:4], [1.0, -0.5])
    assert f[0, 0] == 1.0


def test_single_view_without_flag_or_action_is_the_view_itself():
    env = HistoryObservation(ToyPOMDP(), length=1, include_flag=False, include_prev_action=False)
    obs, info = env.reset(seed=0)
    assert obs.shape == (4,)
    obs, *_ = env.step(0)
    np.testing.assert_array_equal(obs, env.unwrapped._views()[0])


def test_switch_mode_mid_episode_is_exact():
    env = HistoryObservation(ToyPOMDP(), mode="partial")
    env.reset(seed=3)
    for a in (0, 1, 2):
        env.step(a)
    full_now = env.render_observation("full")
    partial_now = env.render_observation("partial")
    env.set_mode("full")
    obs, *_, info = env.step(1)
    assert (
        frames(obs, env)[:, 0].tolist() == [1.0] * 5
    )  # reset + 4 steps: every frame rendered full
    np.testing.assert_array_equal(frames(obs, env)[1], frames(full_now, env)[0])
    assert frames(partial_now, env)[0, 0] == 0.0


def test_full_share_reported_at_episode_end():
    env = HistoryObservation(ToyPOMDP(horizon=10), mode="full")
    env.reset(seed=0)
    for t in range(10):
        if t == 3:
            env.set_mode("partial")
        obs, r, term, trunc, info = env.step(0)
    assert trunc
    # samples acted on: the reset output + outputs of steps 0..8 = 10; full: reset, steps 0-2
    assert info["grl_episode"] == {"full_samples": 4, "samples": 10, "full_share": 0.4}


def test_mixed_mode_draws_are_reproducible_and_follow_p_full():
    def draws(seed):
        env = HistoryObservation(ToyPOMDP(horizon=10_000), mode="mixed", p_full=0.3)
        env.reset(seed=seed)
        return [env.step(0)[-1]["grl_mode"] for _ in range(4000)]

    a, b, c = draws(5), draws(5), draws(6)
    assert a == b and a != c
    assert abs(np.mean([m == "full" for m in a]) - 0.3) < 0.03


def test_mixed_mode_draws_do_not_replay_the_base_envs_random_numbers():
    """Gymnasium seeds an env's np_random from the reset seed: the mode draws must not be the
    same stream, or the first sample's mode would follow the base env's first draw."""
    same = 0
    for seed in range(200):
        env = HistoryObservation(ToyPOMDP(), mode="mixed", p_full=0.5)
        _, info = env.reset(seed=seed)
        base_first = np.random.default_rng(seed).random() < 0.5  # what np_random draws first
        same += (info["grl_mode"] == "full") == base_first
    assert 70 < same < 130  # independent: about half agree (all 200 did before)


def test_full_mode_without_full_obs_is_a_clear_error():
    base = gym.make("CartPole-v1")
    env = HistoryObservation(base, mode="partial")
    env.reset(seed=0)  # partial works without the full view
    env = HistoryObservation(gym.make("CartPole-v1"), mode="full")
    with pytest.raises(ValueError, match=r'info\["full_obs"\]'):
        env.reset(seed=0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"length": 0}, "history length"),
        ({"mode": "ful"}, "unknown history mode"),
        ({"p_full": 1.5}, "p_full"),
        ({"action_position": 9}, "action_position"),
    ],
)
def test_bad_options(kwargs, message):
    with pytest.raises(ValueError, match=message):
        HistoryObservation(ToyPOMDP(), **kwargs)


def test_record_transitions_pairs_obs_and_next_obs():
    env = HistoryObservation(ToyPOMDP(), mode="mixed", p_full=0.5, record_transitions=True)
    obs, info = env.reset(seed=0)
    pending = {"full": info["full_obs"], "partial": info["partial_obs"]}
    mode = info["grl_mode"]
    for _ in range(8):
        obs, r, term, trunc, info = env.step(1)
        t = info["grl_transition"]
        assert t["mode"] == mode
        np.testing.assert_array_equal(t["obs_full"], pending["full"])
        np.testing.assert_array_equal(t["obs_partial"], pending["partial"])
        np.testing.assert_array_equal(t["next_full"], info["full_obs"])
        pending = {"full": info["full_obs"], "partial": info["partial_obs"]}
        mode = info["grl_mode"]
