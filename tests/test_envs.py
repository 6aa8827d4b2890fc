"""Tests of the guided_rl tasks: registration, the views convention (README "Tasks",
docs/guidance.md "Views and frames") and the invariants stated in each task's docstring."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import heuristic
from gymnasium.utils.env_checker import check_env

import guided_rl  # noqa: F401  (registers the tasks)
from guided_rl.envs import TASK_IDS, make_task, register_envs
from guided_rl.envs.lunar_lander import LunarLanderPOMDP, NoisyLunarLander, band_to_obs_y
from guided_rl.envs.mujoco import MUJOCO_TASKS, make_mujoco_task, mujoco_hidden_indices
from guided_rl.envs.rocksample import EAST, NORTH, SAMPLE, SOUTH, WEST, RockSampleEnv

MUJOCO_IDS = [f"guided_rl/{t}-POMDP-v0" for t in MUJOCO_TASKS]
ROCK_IDS = ["guided_rl/RockSample-4-4-v0", "guided_rl/RockSample-5-7-v0", "guided_rl/RockSample-v0"]

# Thesis table 4.2, written out independently of MUJOCO_MASKS: obs size and hidden dims
# (inclusive) per version.
MUJOCO_TABLE = {
    "HalfCheetah": {"v5": (17, 2, 9), "v4": (17, 2, 9)},
    "Hopper": {"v5": (11, 2, 6), "v4": (11, 2, 6)},
    "InvertedDoublePendulum": {"v5": (9, 0, 3), "v4": (11, 0, 3)},
    "Reacher": {"v5": (10, 4, 9), "v4": (11, 4, 10)},
    "Swimmer": {"v5": (8, 1, 5), "v4": (8, 1, 5)},
    "Walker2d": {"v5": (17, 8, 13), "v4": (17, 8, 13)},
}


def _count_time_limits(env: gym.Env) -> int:
    count = 0
    while isinstance(env, gym.Wrapper):
        count += isinstance(env, gym.wrappers.TimeLimit)
        env = env.env
    return count


def _rollout(env: gym.Env, seed: int, steps: int):
    """Observations, full views, rewards and flags of ``steps`` seeded random steps."""
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, info["full_obs"], 0.0, False, False)]
    for _ in range(steps):
        obs, r, te, tr, info = env.step(env.action_space.sample())
        out.append((obs, info["full_obs"], r, te, tr))
        if te or tr:
            obs, info = env.reset()
            out.append((obs, info["full_obs"], 0.0, False, False))
    return out


# --------------------------------------------------------------------------- registration


def test_task_ids_registered_in_order_with_string_entry_points():
    assert TASK_IDS == (
        "guided_rl/RockSample-4-4-v0",
        "guided_rl/RockSample-5-7-v0",
        "guided_rl/RockSample-v0",
        "guided_rl/LunarLander-POMDP-v0",
        "guided_rl/Noisy-LunarLander-v0",
        "guided_rl/HalfCheetah-POMDP-v0",
        "guided_rl/Hopper-POMDP-v0",
        "guided_rl/InvertedDoublePendulum-POMDP-v0",
        "guided_rl/Reacher-POMDP-v0",
        "guided_rl/Swimmer-POMDP-v0",
        "guided_rl/Walker2d-POMDP-v0",
    )
    for task_id in TASK_IDS:
        spec = gym.spec(task_id)
        assert isinstance(spec.entry_point, str) and ":" in spec.entry_point
        assert spec.namespace == "guided_rl"
    register_envs()  # idempotent: no error, nothing changes
    register_envs()
    assert all(gym.spec(t) is gym.registry[t] for t in TASK_IDS)


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_one_time_limit_with_the_spec_limit(task_id):
    env = gym.make(task_id)
    if task_id in MUJOCO_IDS:
        base_id = task_id.split("/")[1].replace("-POMDP-v0", "")
        expected = gym.spec(f"{base_id}-v5").max_episode_steps
        assert expected == gym.spec(f"{base_id}-v4").max_episode_steps
    elif "RockSample" in task_id:
        expected = 100
    else:
        expected = 1000
    assert env.spec.max_episode_steps == expected
    assert _count_time_limits(env) == 1
    env.close()


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_check_env_and_full_obs_contract(task_id):
    env = gym.make(task_id)
    # Render modes are checked for RockSample (text); Box2D human / MuJoCo need a display.
    skip_render = "RockSample" not in task_id
    check_env(env, skip_render_check=skip_render)
    if task_id not in MUJOCO_IDS:  # MuJoCo: unwrapped is the plain Gymnasium env
        check_env(env.unwrapped, skip_render_check=skip_render)
    obs, info = env.reset(seed=1)
    assert obs.shape == info["full_obs"].shape and obs.dtype == info["full_obs"].dtype
    assert obs in env.observation_space
    for _ in range(5):
        obs, _, te, tr, info = env.step(env.action_space.sample())
        assert obs.shape == info["full_obs"].shape and obs.dtype == info["full_obs"].dtype
        assert obs is not info["full_obs"]
        if te or tr:
            break
    env.close()


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_same_seed_same_trajectory(task_id):
    a = _rollout(gym.make(task_id), seed=11, steps=40)
    b = _rollout(gym.make(task_id), seed=11, steps=40)
    assert len(a) == len(b)
    for (o1, f1, r1, te1, tr1), (o2, f2, r2, te2, tr2) in zip(a, b):
        assert np.array_equal(o1, o2) and np.array_equal(f1, f2)
        assert (r1, te1, tr1) == (r2, te2, tr2)


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_spec_json_round_trip_rebuilds_the_task(task_id):
    env = gym.make(task_id)
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    rebuilt = gym.make(spec)
    o1, i1 = env.reset(seed=5)
    o2, i2 = rebuilt.reset(seed=5)
    assert np.array_equal(o1, o2) and np.array_equal(i1["full_obs"], i2["full_obs"])


def test_make_task_unknown_id_suggests_close_match():
    with pytest.raises(
        ValueError, match=r"unknown task 'guided_rl/Hoper-POMDP-v0' \(did you mean .*\); known"
    ) as e:
        make_task("guided_rl/Hoper-POMDP-v0")
    assert "did you mean 'guided_rl/Hopper-POMDP-v0'" in str(e.value)
    assert "guided_rl/RockSample-4-4-v0" in str(e.value)
    with pytest.raises(ValueError, match="did you mean 'guided_rl/RockSample-5-7-v0'"):
        make_task("RockSample-5-7-v0")
    env = make_task("guided_rl/RockSample-4-4-v0")
    assert env.observation_space.shape == (13,)


# --------------------------------------------------------------------------- RockSample


@pytest.mark.parametrize(
    "task_id, n, k", [("guided_rl/RockSample-4-4-v0", 4, 4), ("guided_rl/RockSample-5-7-v0", 5, 7)]
)
def test_rocksample_sizes_and_layout(task_id, n, k):
    env = gym.make(task_id)
    rs = env.unwrapped
    size = k + 2 * n + 1
    assert env.observation_space == gym.spaces.Box(0, 2, (size,), np.float32)
    assert env.action_space == gym.spaces.Discrete(5 + k)
    assert size == {4: 13, 5: 18}[n]
    # frame = flag + view + one-hot previous action: the thesis's 23 / 31
    assert 1 + size + (5 + k) == {4: 23, 5: 31}[n] == 7 + 2 * n + 2 * k
    assert rs.history_action_position == k + 2 * n
    assert rs.hidden_indices == tuple(range(k))
    assert rs.start == (0, 2)
    if n == 4:
        assert rs.rock_positions == ((3, 1), (2, 1), (1, 3), (1, 0))
    else:
        assert rs.rock_positions == ((1, 0), (2, 1), (1, 2), (2, 2), (4, 2), (0, 3), (3, 4))


@pytest.mark.parametrize(
    "task_id, n", [("guided_rl/RockSample-4-4-v0", 4), ("guided_rl/RockSample-5-7-v0", 5)]
)
def test_rocksample_east_at_once_scores_thesis_figure(task_id, n):
    env = gym.make(task_id)
    env.reset(seed=0)
    ret, t = 0.0, 0
    while True:
        _, r, te, tr, _ = env.step(EAST)
        ret += 0.95**t * r
        t += 1
        if te or tr:
            break
    assert te and not tr and t == n
    assert ret == pytest.approx(10 * 0.95 ** (n - 1))
    assert round(ret, 3) == {4: 8.574, 5: 8.145}[n]


def test_rocksample_views_and_one_hot_position():
    env = gym.make("guided_rl/RockSample-5-7-v0")
    k, n = 7, 5
    env.action_space.seed(3)
    obs, info = env.reset(seed=3)
    for _ in range(60):
        full = info["full_obs"]
        assert np.all(obs[:k] == 0)  # rock values hidden
        assert np.array_equal(obs[k:], full[k:])  # the rest is the same
        x, y = env.unwrapped.position
        assert np.array_equal(full[k : k + n], np.eye(n, dtype=np.float32)[x])
        assert np.array_equal(full[k + n : k + 2 * n], np.eye(n, dtype=np.float32)[y])
        assert set(np.unique(full[:k])) <= {0.0, 1.0, 2.0}
        a = int(env.action_space.sample())
        a = a if a not in (NORTH, SOUTH, WEST, EAST, SAMPLE) else 5 + a % k  # stay alive
        obs, _, te, tr, info = env.step(a)
        assert info["full_obs"][-1] in (1.0, 2.0)  # a check always reads bad or good
        if te or tr:
            obs, info = env.reset()
    obs, _, _, _, info = env.step(NORTH)
    assert info["full_obs"][-1] == 0.0  # no reading after a move


def test_rocksample_rock_values_random_per_reset():
    env = RockSampleEnv(4, 4)
    values = np.array([env.reset(seed=s)[1]["full_obs"][:4] for s in range(400)])
    assert set(np.unique(values)) == {1.0, 2.0}
    assert np.mean(values == 2.0) == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize(
    "moves, bump",
    [([], WEST), ([SOUTH, SOUTH], SOUTH), ([NORTH], NORTH)],
    ids=["west-at-x0", "south-at-y0", "north-at-top"],
)
def test_rocksample_bump_ends_with_penalty(moves, bump):
    env = gym.make("guided_rl/RockSample-4-4-v0")
    env.reset(seed=0)
    for a in moves:
        _, r, te, _, _ = env.step(a)
        assert r == 0.0 and not te
    before = env.unwrapped.position
    _, r, te, tr, _info = env.step(bump)
    assert r == -100.0 and te and not tr
    assert env.unwrapped.position == before  # position unchanged


def test_rocksample_moves():
    env = gym.make("guided_rl/RockSample-4-4-v0")
    env.reset(seed=0)
    path = [(NORTH, (0, 3)), (EAST, (1, 3)), (SOUTH, (1, 2)), (WEST, (0, 2)), (5, (0, 2))]
    for a, cell in path:
        _, r, te, _, info = env.step(a)
        assert r == 0.0 and not te and env.unwrapped.position == cell
        x = np.flatnonzero(info["full_obs"][4:8])
        y = np.flatnonzero(info["full_obs"][8:12])
        assert (x.tolist(), y.tolist()) == ([cell[0]], [cell[1]])


def test_rocksample_sample_empty_cell_ends_with_penalty():
    env = gym.make("guided_rl/RockSample-4-4-v0")
    env.reset(seed=0)  # start (0, 2) holds no rock
    _, r, te, _, _ = env.step(SAMPLE)
    assert r == -100.0 and te


def _seed_with_rock(env, rock, value):
    for seed in range(200):
        _, info = env.reset(seed=seed)
        if info["full_obs"][rock] == value:
            return seed
    raise AssertionError("no seed found")


@pytest.mark.parametrize("value, reward", [(2.0, 10.0), (1.0, -10.0)], ids=["good", "bad"])
def test_rocksample_sample_rock_then_it_is_sampled(value, reward):
    env = gym.make("guided_rl/RockSample-4-4-v0")
    _seed_with_rock(env, 3, value)  # rock 3 at (1, 0)
    for a in (EAST, SOUTH, SOUTH):
        env.step(a)
    assert env.unwrapped.position == (1, 0)
    obs, r, te, _, info = env.step(SAMPLE)
    assert r == reward and not te
    assert info["full_obs"][3] == 0.0 and obs[3] == 0.0
    # checking the sampled rock (distance 0) reads bad
    _, r, te, _, info = env.step(5 + 3)
    assert r == 0.0 and not te and info["full_obs"][-1] == 1.0
    # sampling it again is the empty-cell penalty
    _, r, te, _, _ = env.step(SAMPLE)
    assert r == -100.0 and te


def test_rocksample_check_at_distance_zero_always_right():
    env = RockSampleEnv(4, 4, start=(1, 0))  # on rock 3
    readings = []
    for seed in range(100):
        _, info = env.reset(seed=seed)
        truth = info["full_obs"][3]
        for _ in range(10):
            _, _, _, _, info = env.step(5 + 3)
            readings.append(info["full_obs"][-1] == truth)
    assert all(readings)


@pytest.mark.parametrize("distance, d", [("euclidean", math.hypot(10, 10)), ("manhattan", 20.0)])
def test_rocksample_check_accuracy_matches_formula(distance, d):
    env = RockSampleEnv(11, 1, rock_positions=[(10, 10)], start=(0, 0), distance=distance)
    p = (1 + 2 ** (-d / 20)) / 2
    assert env.distance_to(0) == pytest.approx(d)
    assert env.check_accuracy(0) == pytest.approx(p)
    correct, trials = 0, 0
    for seed in range(100):
        _, info = env.reset(seed=seed)
        truth = info["full_obs"][0]
        for _ in range(50):
            _, _, _, _, info = env.step(5)
            correct += info["full_obs"][-1] == truth
            trials += 1
    sd = math.sqrt(p * (1 - p) / trials)
    assert abs(correct / trials - p) < 4 * sd  # euclidean 0.806 vs manhattan 0.75: 10 sd apart


def test_rocksample_truncates_at_100_steps():
    env = gym.make("guided_rl/RockSample-4-4-v0")
    env.reset(seed=0)
    for t in range(1, 101):
        _, _, te, tr, _ = env.step(5)  # check rock 0: never ends the episode
        assert not te
        assert tr == (t == 100)


def test_rocksample_general_id_kwargs():
    env = gym.make("guided_rl/RockSample-v0", n=5, k=7, distance="manhattan")
    assert env.unwrapped.rock_positions[0] == (1, 0) and env.unwrapped.distance == "manhattan"
    env = gym.make(
        "guided_rl/RockSample-v0", n=3, k=2, rock_positions=[(0, 0), (2, 2)], start=(1, 1)
    )
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2 + 6 + 1,) and env.action_space.n == 7
    generated = RockSampleEnv(6, 5)  # no classic layout: a fixed generated one
    assert generated.rock_positions == RockSampleEnv(6, 5).rock_positions
    assert len(set(generated.rock_positions)) == 5


def test_rocksample_reference_values_by_hand_and_for_the_classic_layout():
    from guided_rl.envs.rocksample import RockSampleEnv

    # One rock below the start: sample it (+10 at t=1) and leave (+10 at t=3) when it is good,
    # leave at once (+10 at t=1) when it is bad; each with probability 1/2.
    tiny = RockSampleEnv(n=2, k=1, rock_positions=[(0, 0)], start=(0, 1))
    assert tiny.exit_value() == pytest.approx(9.5)
    assert tiny.full_information_value() == pytest.approx((10 * 0.95 + 10 * 0.95**3 + 9.5) / 2)
    classic = RockSampleEnv(n=4, k=4)
    assert classic.exit_value() == pytest.approx(8.57375)
    assert classic.full_information_value() == pytest.approx(22.41, abs=0.005)  # issue 11
    # 3 steps reach no exit, only rock (1, 3), sampled at t=2 when good
    assert classic.full_information_value(horizon=3) == pytest.approx(0.5 * 10 * 0.95**2)


def test_rocksample_ansi_render():
    env = gym.make("guided_rl/RockSample-4-4-v0", render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert isinstance(text, str) and "@" in text
    assert text.splitlines()[1].startswith("2 |")  # y = 2 is the second row from the top


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            {"n": 4, "k": 2, "rock_positions": [(0, 0), (4, 1)]},
            r"rock 1 \(4, 1\) lies outside the 4x4 grid",
        ),
        (
            {"n": 4, "k": 2, "rock_positions": [(1, 1), (1, 1)]},
            r"distinct; \(1, 1\) appears more than once",
        ),
        ({"n": 4, "k": 3, "rock_positions": [(1, 1), (2, 2)]}, r"has 2 rocks, but k=3"),
        ({"n": 4, "k": 4, "start": (0, -1)}, r"start \(0, -1\) lies outside the 4x4 grid"),
        (
            {"n": 4, "k": 1, "rock_positions": [(1, 1.5)]},
            r"rock 0 must be an \(x, y\) pair of ints",
        ),
        ({"n": 0, "k": 1}, r"n must be an int >= 1"),
        ({"n": 2, "k": 5}, r"k=5 rocks do not fit on a 2x2 grid"),
        ({"n": 4, "k": 4, "distance": "chebyshev"}, r"distance must be 'euclidean' or 'manhattan'"),
    ],
)
def test_rocksample_bad_layout_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RockSampleEnv(**kwargs)
    with pytest.raises(ValueError, match=message):  # also through gym.make
        gym.make("guided_rl/RockSample-v0", **kwargs)


# --------------------------------------------------------------------------- LunarLander-POMDP


def _heuristic_pair(env_kwargs=None, seed=3):
    """Run a heuristic landing on the POMDP and on the plain LunarLander-v3, step by step."""
    env = gym.make("guided_rl/LunarLander-POMDP-v0", **(env_kwargs or {}))
    base = gym.make("LunarLander-v3", continuous=True)
    obs, info = env.reset(seed=seed)
    bobs, _ = base.reset(seed=seed)
    steps = [(obs, info, bobs, 0.0, 0.0, False, False, False, False)]
    while True:
        a = heuristic(base, bobs)
        obs, r, te, tr, info = env.step(a)
        bobs, br, bte, btr, _ = base.step(a)
        steps.append((obs, info, bobs, r, br, te, bte, tr, btr))
        if te or tr or bte or btr:
            return env, steps


def test_lunar_pomdp_band_thresholds():
    assert band_to_obs_y(0.5) == pytest.approx(0.41)
    assert band_to_obs_y(0.75) == pytest.approx(0.91)
    assert band_to_obs_y(1.0) == pytest.approx(1.41)
    env = gym.make("guided_rl/LunarLander-POMDP-v0")
    assert env.unwrapped.blind_y_range == pytest.approx((0.41, 0.91))
    assert env.unwrapped.hidden_indices is None
    custom = LunarLanderPOMDP(blind_band=(0.25, 0.5))
    assert custom.blind_y_range == pytest.approx((band_to_obs_y(0.25), 0.41))


def test_lunar_pomdp_heuristic_landing_full_view_alarm_and_blind_band():
    env, steps = _heuristic_pair()
    low, high = env.unwrapped.blind_y_range
    blind_steps = 0
    for _i, (obs, info, bobs, r, br, te, bte, tr, btr) in enumerate(steps):
        full = info["full_obs"]
        assert np.array_equal(full[:8], bobs)  # full view = base observation
        assert (r, te, tr) == (br, bte, btr)  # reward and termination from the true state
        inside = low < float(bobs[1]) < high
        assert info["blind"] == inside
        assert full[8] == (-1.0 if inside else 1.0)
        if inside:
            blind_steps += 1
            assert np.all(obs[:8] == 0.0) and obs[8] == -1.0
        else:
            assert np.array_equal(obs, full)
    assert not steps[0][1]["blind"] and steps[0][2][1] > high  # starts above the band
    assert 5 < blind_steps < len(steps) - 5  # passes through the band and out below it
    assert steps[-1][5]  # the heuristic lands (terminates) within the time limit
    assert steps[-1][2][1] < low


def test_lunar_pomdp_hold_repeats_last_reading():
    _, steps = _heuristic_pair({"blind_fill": "hold"})
    last = None
    seen = False
    for obs, info, *_ in steps:
        if info["blind"]:
            seen = True
            assert np.array_equal(obs[:8], last) and obs[8] == -1.0
        else:
            last = info["full_obs"][:8]
            assert np.array_equal(obs, info["full_obs"])
    assert seen


def test_lunar_pomdp_hold_zeros_before_first_reading_and_kwargs_go_to_base():
    env = LunarLanderPOMDP(blind_band=(0.9, 1.1), blind_fill="hold", gravity=-5.0)  # start inside
    assert env.base.gravity == -5.0 and env.base.continuous
    obs, info = env.reset(seed=0)
    assert info["blind"] and np.all(obs[:8] == 0.0) and obs[8] == -1.0


def test_lunar_pomdp_rgb_render_draws_band():
    env = gym.make("guided_rl/LunarLander-POMDP-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    plain = env.unwrapped.base.render()
    assert frame.shape == plain.shape == (400, 600, 3) and frame.dtype == np.uint8
    top, bottom = 100, 200  # world y in (H/2, 3H/4) -> rows 100..200 from the top
    assert np.array_equal(frame[:top], plain[:top]) and np.array_equal(
        frame[bottom:], plain[bottom:]
    )
    expected = ((plain[top:bottom].astype(np.uint16) + 128) // 2).astype(np.uint8)
    assert np.array_equal(frame[top:bottom], expected)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"blind_band": (0.8, 0.3)}, "low < high"),
        ({"blind_band": 0.5}, "two fractions"),
        ({"blind_fill": "blur"}, "blind_fill must be 'zeros' or 'hold'"),
    ],
)
def test_lunar_pomdp_bad_options(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LunarLanderPOMDP(**kwargs)


# --------------------------------------------------------------------------- Noisy-LunarLander


def _noisy_rollout(seed, steps, sigma=0.05):
    env = gym.make("guided_rl/Noisy-LunarLander-v0", sigma=sigma)
    base = gym.make("LunarLander-v3", continuous=True)
    obs, info = env.reset(seed=seed)
    bobs, _ = base.reset(seed=seed)
    diffs, fulls, bases, rewards = [obs - info["full_obs"]], [info["full_obs"]], [bobs], []
    for _ in range(steps):
        a = heuristic(base, bobs)
        obs, r, te, tr, info = env.step(a)
        bobs, br, bte, btr, _ = base.step(a)
        rewards.append((r, te, tr, br, bte, btr))
        diffs.append(obs - info["full_obs"])
        fulls.append(info["full_obs"])
        bases.append(bobs)
        if te or tr:
            seed += 1
            obs, info = env.reset(seed=seed)
            bobs, _ = base.reset(seed=seed)
            diffs.append(obs - info["full_obs"])
            fulls.append(info["full_obs"])
            bases.append(bobs)
    return np.array(diffs), np.array(fulls), np.array(bases), rewards


def test_noisy_lunar_noise_statistics_and_base_unaffected():
    diffs, fulls, bases, rewards = _noisy_rollout(seed=0, steps=2500)
    n = len(diffs)
    assert diffs.shape[1] == 8
    assert np.all(np.abs(diffs.mean(axis=0)) < 5 * 0.05 / math.sqrt(n))
    assert np.allclose(diffs.std(axis=0), 0.05, rtol=0.08)
    assert np.array_equal(fulls, bases)  # full view = the base env's observation
    assert all(r == br and te == bte and tr == btr for r, te, tr, br, bte, btr in rewards)


def test_noisy_lunar_seeded_noise():
    d1, *_ = _noisy_rollout(seed=4, steps=30)
    d2, *_ = _noisy_rollout(seed=4, steps=30)
    d3, *_ = _noisy_rollout(seed=5, steps=30)
    assert np.array_equal(d1, d2)
    assert not np.allclose(d1[:5], d3[:5])


def test_noisy_lunar_space_widened_and_options():
    env = gym.make("guided_rl/Noisy-LunarLander-v0")
    base_space = gym.make("LunarLander-v3").observation_space
    assert env.observation_space.shape == (8,) and env.unwrapped.hidden_indices is None
    assert np.allclose(env.observation_space.low, base_space.low - 1.0)  # 20 sigma = 1
    assert np.allclose(env.observation_space.high, base_space.high + 1.0)
    obs, info = env.reset(seed=0)
    assert info["full_obs"][6] == 0.0 and obs in env.observation_space
    quiet = NoisyLunarLander(sigma=0.0)
    obs, info = quiet.reset(seed=0)
    assert np.array_equal(obs, info["full_obs"])
    with pytest.raises(ValueError, match=r"sigma must be finite and >= 0.*-0.1"):
        NoisyLunarLander(sigma=-0.1)


# --------------------------------------------------------------------------- MuJoCo


@pytest.mark.parametrize("version", ["v5", "v4"])
@pytest.mark.parametrize("task", MUJOCO_TASKS)
def test_mujoco_full_view_bit_identical_and_mask(task, version):
    size, start, stop = MUJOCO_TABLE[task][version]
    hidden = np.zeros(size, dtype=bool)
    hidden[start : stop + 1] = True
    env = gym.make(f"guided_rl/{task}-POMDP-v0", version=version)
    base = gym.make(f"{task}-{version}")
    assert type(env.unwrapped) is type(base.unwrapped)  # the version kwarg picks the base
    assert env.observation_space.shape == (size,)
    assert env.get_wrapper_attr("hidden_indices") == tuple(range(start, stop + 1))
    assert mujoco_hidden_indices(task, version) == tuple(range(start, stop + 1))
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    bobs, _ = base.reset(seed=0)
    for _t in range(60):
        full = info["full_obs"]
        assert full.dtype == bobs.dtype and np.array_equal(full, bobs)
        assert np.all(obs[hidden] == 0.0)
        assert np.array_equal(obs[~hidden], full[~hidden])
        a = env.action_space.sample()
        obs, r, te, tr, info = env.step(a)
        bobs, br, bte, btr, _ = base.step(a)
        assert r == br and te == bte and tr == btr
        if te or tr:
            break


def test_mujoco_truncation_matches_base_reacher():
    env = gym.make("guided_rl/Reacher-POMDP-v0")
    base = gym.make("Reacher-v5")
    env.reset(seed=0)
    base.reset(seed=0)
    a = np.zeros(2, dtype=np.float32)
    for t in range(1, 51):
        _, _, te, tr, _ = env.step(a)
        _, _, bte, btr, _ = base.step(a)
        assert (te, tr) == (bte, btr) and tr == (t == 50)


def test_mujoco_kwargs_and_bad_options():
    env = gym.make("guided_rl/Hopper-POMDP-v0", version="v4", healthy_reward=2.0)
    assert type(env.unwrapped).__module__.endswith("hopper_v4")
    assert env.unwrapped._healthy_reward == 2.0
    with pytest.raises(ValueError, match=r"version must be one of \['v4', 'v5'\].*'v3'"):
        make_mujoco_task("Hopper", version="v3")
    with pytest.raises(ValueError, match="unknown MuJoCo task 'Hoper'"):
        make_mujoco_task("Hoper")
    with pytest.raises(TypeError, match="not_an_option"):
        gym.make("guided_rl/Swimmer-POMDP-v0", not_an_option=1)
    # an option that adds dims would shift the layout under the mask: refused, naming it
    with pytest.raises(ValueError, match="observes 12 dims, not the 11 its mask"):
        gym.make("guided_rl/Hopper-POMDP-v0", exclude_current_positions_from_observation=False)


def test_reacher_partial_view_is_blind_to_the_target():
    """docs/results.md's Reacher bound rests on this: with the same arm and actions, two
    different targets give identical partial views (and different full views)."""
    from guided_rl.envs.mujoco import make_mujoco_task

    def play(target):
        env = make_mujoco_task("Reacher", version="v4")
        env.reset(seed=3)
        base = env.unwrapped
        qpos = base.data.qpos.copy()
        qpos[2:4] = target
        base.set_state(qpos, base.data.qvel.copy())
        rng = np.random.default_rng(0)
        partial, full = [], []
        for _ in range(50):
            obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, size=2))
            partial.append(obs)
            full.append(base._get_obs())
            if terminated or truncated:
                break
        return np.array(partial), np.array(full)

    partial_a, full_a = play([0.1, 0.05])
    partial_b, full_b = play([-0.15, -0.1])
    assert len(partial_a) == 50  # a whole episode of Reacher (its time limit is 50)
    np.testing.assert_array_equal(partial_a, partial_b)
    assert not np.allclose(full_a[:, 4:6], full_b[:, 4:6])  # the targets the full view shows
