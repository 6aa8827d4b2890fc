"""The methods registry and the asymmetric critics (docs/methods.md).

Each test would fail if a critic silently read the actor's (partial) view, if a privileged
value reached a test episode, or if a run's recorded regime were not what it trained."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
import torch as th

from guided_rl.analysis.report import aggregate_frame
from guided_rl.analysis.runs import load_runs, thesis_labels
from guided_rl.cli import main
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.tasks import make_task
from guided_rl.experiments.train import build, make_env, make_test_env
from guided_rl.methods import METHODS, REGIMES, get_method

ROCK = "guided_rl/RockSample-4-4-v0"
HOPPER = "guided_rl/Hopper-POMDP-v0"
ASYMMETRIC = [name for name, m in METHODS.items() if m.asymmetric]
SMALL = {
    "ppo": {"n_steps": 64, "batch_size": 32, "n_epochs": 1},
    "trpo": {"n_steps": 64},
    "copos": {"n_steps": 64},
    "sac": {
        "learning_starts": 32,
        "batch_size": 16,
        "buffer_size": 2000,
        "policy_kwargs": {"net_arch": [16, 16]},
    },
}


def config(algo, regime, task=None, **fields):
    task = task or (HOPPER if algo == "sac" else ROCK)
    return TrainConfig(
        task=task, algo=algo, regime=regime, steps=256, n_envs=2, algo_kwargs=SMALL[algo], **fields
    )


def test_every_regime_is_a_registered_method_and_typos_are_named():
    assert REGIMES[:3] == ("full", "partial", "guided")
    for name in REGIMES:
        teacher = "runs/teacher" if METHODS[name].teacher else None
        TrainConfig(task=ROCK, algo="trpo", regime=name, steps=100, teacher=teacher)
    with pytest.raises(ValueError, match="did you mean 'asymmetric'"):
        get_method("asymmetirc")


@pytest.mark.parametrize("regime", ASYMMETRIC)
def test_training_envs_append_the_critics_part_and_test_envs_hide_it(regime):
    cfg = config("trpo", regime)
    train_env, test_env = make_env(cfg, "partial", training=True), make_test_env(cfg)
    task = make_task(ROCK, {})
    obs, info = train_env.reset(seed=3)
    hidden, _ = test_env.reset(seed=3)
    _, raw = task.reset(seed=3)
    for _ in range(12):
        actor_size = train_env.get_wrapper_attr("actor_size")
        actor, extra = obs[:actor_size], obs[actor_size:]
        np.testing.assert_array_equal(actor, info["partial_obs"])
        if METHODS[regime].critic == "full_history":
            np.testing.assert_array_equal(extra, info["full_obs"])
        else:  # the partial history (h), then the full view of this step as the task gives it
            history, view = extra[:actor_size], extra[actor_size:]
            np.testing.assert_array_equal(history, info["partial_obs"])
            np.testing.assert_array_equal(view, np.asarray(raw["full_obs"], np.float32))
        assert extra.any(), "the critic's part must hold the full view"
        np.testing.assert_array_equal(hidden[:actor_size], actor)
        assert not hidden[actor_size:].any(), "a test episode must carry no privileged value"
        action = train_env.action_space.sample()
        obs, _, term, trunc, info = train_env.step(action)
        hidden, *_ = test_env.step(action)
        *_, raw = task.step(action)
        if term or trunc:
            break


def _value_and_action(model, obs):
    obs_t = th.as_tensor(obs[None])
    policy = model.policy
    if hasattr(policy, "critic") and hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
        action = policy.actor(obs_t, deterministic=True)
        fixed = th.zeros_like(action)  # Q at one action: what the critic reads of the state
        value = policy.critic(obs_t, fixed)[0]
        return value.detach().numpy(), action.detach().numpy()
    dist = policy.get_distribution(obs_t).distribution
    params = dist.logits if hasattr(dist, "logits") else dist.mean
    return policy.predict_values(obs_t).detach().numpy(), params.detach().numpy()


@pytest.mark.parametrize("algo", ["ppo", "trpo", "copos", "sac"])
@pytest.mark.parametrize("regime", ASYMMETRIC)
def test_the_critic_reads_the_privileged_part_and_the_actor_does_not(algo, regime):
    venv, model, *_ = build(config(algo, regime))
    actor_size = venv.get_attr("actor_size")[0]
    obs = venv.reset()[0]
    rng = np.random.default_rng(0)
    value, action = _value_and_action(model, obs)

    privileged = obs.copy()
    privileged[actor_size:] += rng.normal(size=obs.size - actor_size).astype(np.float32)
    value2, action2 = _value_and_action(model, privileged)
    np.testing.assert_array_equal(action2, action)  # the actor never reads the critic's part
    assert not np.allclose(value2, value), "the critic must read the privileged part"

    observed = obs.copy()
    observed[:actor_size] += rng.normal(size=actor_size).astype(np.float32)
    value3, action3 = _value_and_action(model, observed)
    assert not np.allclose(action3, action)
    # every asymmetric critic reads its own part only (the unbiased one has its own copy of
    # the partial history there), whatever the actor's samples are
    np.testing.assert_array_equal(value3, value)
    venv.close()


def test_an_asymmetric_policy_takes_a_list_net_arch_as_separate_layers_of_one_size():
    kwargs = {**SMALL["trpo"], "policy_kwargs": {"net_arch": [16, 16]}}
    venv, model, *_ = build(dataclasses.replace(config("trpo", "asymmetric"), algo_kwargs=kwargs))
    extractor = model.policy.mlp_extractor
    assert extractor.latent_dim_pi == extractor.latent_dim_vf == 16
    actor = {id(p) for p in extractor.policy_net.parameters()}
    assert not actor & {id(p) for p in extractor.value_net.parameters()}  # nothing shared
    venv.close()


def test_the_unbiased_critic_reads_the_partial_history_even_on_an_actors_full_sample():
    """V(h, s): on a full sample (a guided actor's, flag 1) the actor's part is the full
    history, the critic's part still the partial history h and the full view s."""
    cfg = config("trpo", "asymmetric-unbiased")
    env = make_env(cfg, "full", training=True)
    obs, info = env.reset(seed=0)
    for _ in range(6):
        actor_size = env.get_wrapper_attr("actor_size")
        history = env.get_wrapper_attr("history")
        actor, extra = obs[:actor_size], obs[actor_size:]
        np.testing.assert_array_equal(actor, info["full_obs"])
        np.testing.assert_array_equal(extra[:actor_size], info["partial_obs"])
        np.testing.assert_array_equal(extra[actor_size:], history.split_frames(actor)[1][0])
        assert actor[0] == 1 and extra[0] == 0  # the newest frame's flags: full, partial
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        if term or trunc:
            break


@pytest.mark.parametrize("algo", ["trpo", "copos"])
def test_only_a_critic_that_reads_the_full_state_explains_returns_set_by_the_hidden_part(algo):
    from stable_baselines3.common.utils import explained_variance

    def explained(regime):
        cfg = TrainConfig(
            task="grl-test/Coin-v0", algo=algo, regime=regime, steps=2000, n_envs=2, seed=0,
            algo_kwargs={"n_steps": 100},
        )  # fmt: skip
        venv, model, *_ = build(cfg)
        model.learn(cfg.steps)
        buffer = model.rollout_buffer  # the last batch: values before its critic update
        venv.close()
        return explained_variance(buffer.values.flatten(), buffer.returns.flatten())

    # Returns are ±(steps to go): the coin explains nearly all of their variance. After 10
    # iterations the full-state critics explain about 0.8 of it (seed 0), the partial one 0.
    assert explained("partial") < 0.2
    for regime in ("asymmetric", "asymmetric-unbiased"):
        assert explained(regime) > 0.6, regime


@pytest.mark.parametrize("algo", ["trpo", "sac"])
def test_guided_asymmetric_mixes_the_actors_samples_only(tmp_path, algo):
    """After p_full reached 0, the actor's samples are partial (flag 0) while the critic's part
    is the full history (flag 1) in every sample the algorithm learns from."""
    out = tmp_path / algo
    steps = 2 * 64 * 4 if algo == "trpo" else 400
    argv = [
        "train", "--task", HOPPER if algo == "sac" else ROCK, "--algo", algo,
        "--regime", "guided-asymmetric", "--steps", str(steps), "--n-envs", "2",
        "--schedule-end", "0.25", "--no-progress", "--out", str(out),
    ]  # fmt: skip
    for key, value in SMALL[algo].items():
        argv += ["--set", f"{key}={json.dumps(value)}"]
    assert main(argv) == 0
    assert json.loads((out / "config.json").read_text())["regime"] == "guided-asymmetric"
    import guided_rl

    run = guided_rl.load(out)
    env = run.make_env()
    history = env.get_wrapper_attr("history")
    frame, actor_size = history.frame_size, env.get_wrapper_attr("actor_size")
    if algo == "trpo":
        # The last iteration's batch (p_full = 0): rebuild the run and look at its samples.
        progress = pd.read_csv(out / "progress.csv")
        assert progress["p_full"].iloc[-1] == 0 and progress["p_full"].iloc[0] == 1
        venv, model, guidance, *_ = build(run.config)
        model.learn(64 * 2 * 3, callback=guidance)
        obs = model.rollout_buffer.observations.reshape(-1, actor_size * 2)
    else:
        venv, model, guidance, *_ = build(run.config)
        model.learn(300, callback=guidance)
        size = model.replay_buffer.size()
        obs = model.replay_buffer.observations[:size].reshape(-1, actor_size * 2)
    actor_flags = obs[:, :actor_size:frame]
    critic_flags = obs[:, actor_size::frame]
    assert (critic_flags[:, 0] == 1).all(), "the critic always reads the full history"
    assert (actor_flags[:, 0] == 0).any(), "the actor trains on partial samples"
    if algo == "trpo":
        assert (actor_flags[:, 0] == 0).all()
    else:
        assert (actor_flags[:, 0] == 1).any(), "early SAC transitions are full"
    venv.close()


def test_reports_name_the_methods_and_compare_each_with_partial(tmp_path):
    assert thesis_labels(ROCK, "ppo", "asymmetric") == (
        "RockSample(4,4)",
        "PPO-asymmetric",
        "partial",
    )
    assert thesis_labels(ROCK, "trpo", "full")[1:] == ("TRPO", "full")
    assert thesis_labels(ROCK, "recurrentppo", "guided")[1] == "RecurrentPPO-guided"
    for regime, seeds in (("partial", (0, 1)), ("asymmetric", (0, 1))):
        for seed in seeds:
            out = tmp_path / regime / f"seed{seed}"
            argv = [
                "train", "--task", ROCK, "--algo", "trpo", "--regime", regime,
                "--steps", "512", "--seed", str(seed), "--set", "n_steps=128",
                "--no-progress", "--out", str(out),
            ]  # fmt: skip
            assert main(argv) == 0
    table = aggregate_frame(load_runs([tmp_path]), n_boot=50)
    rows = table[table["statistic"] == "probability_of_improvement"]
    assert rows["regime"].tolist() == ["asymmetric>partial"]


def test_a_preset_runs_a_new_method_next_to_its_partial_cells():
    from guided_rl.analysis.summary import preset_mismatch
    from guided_rl.experiments.presets import get_preset

    preset = get_preset("table4.6")
    runs = preset.runs(seeds=1, tasks=["RockSample-4-4"], regimes=["partial", "asymmetric"])
    partial = [r for r in runs if r.regime == "partial"]
    asymmetric = [r for r in runs if r.regime == "asymmetric"]
    assert [r.algo for r in asymmetric] == [r.algo for r in partial] == ["copos", "trpo"]
    for mine, base in zip(asymmetric, partial):
        assert mine.differences(base) == ["regime"]
        assert preset_mismatch(mine.to_dict()) is None
    with pytest.raises(ValueError, match="unknown regime"):
        preset.runs(seeds=1, regimes=["asymetric"])


def test_recurrentppo_learns_its_memory_on_one_frame_and_carries_it_through_test_episodes(
    tmp_path,
):
    import guided_rl
    from guided_rl.experiments.evaluation import episode_results

    out = tmp_path / "lstm"
    argv = [
        "train", "--task", ROCK, "--algo", "recurrentppo", "--regime", "guided",
        "--steps", "256", "--set", "n_steps=128", "--set", "batch_size=64", "--set", "n_epochs=1",
        "--no-progress", "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    meta = json.loads((out / "config.json").read_text())["_meta"]
    assert meta["history"]["length"] == 1
    assert meta["algorithm_class"].endswith(":BaselinesRecurrentPPO")
    run = guided_rl.load(out)
    env = run.make_env()
    # The evaluation's episode, played by hand with the LSTM state carried from step to step.
    obs, _ = env.reset(seed=7)
    state, start, total, done = None, np.ones(1, bool), 0.0, False
    while not done:
        action, state = run.model.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, bool)
        obs, reward, terminated, truncated, _ = env.step(action)
        total, done = total + float(reward), terminated or truncated
    assert state is not None
    given, predict = [], run.model.predict

    def recording(obs, state=None, episode_start=None, deterministic=False):
        given.append((state, bool(episode_start[0])))
        return predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)

    run.model.predict = recording
    assert episode_results(run.model, env, 1, True, seed=7)["return"] == [total]
    assert given[0] == (None, True) and len(given) > 1
    assert all(s is not None and not start for s, start in given[1:]), "memory dropped"


@pytest.mark.parametrize("style", ["baselines", "fast"])
@pytest.mark.parametrize("regime", ASYMMETRIC)
def test_recurrent_asymmetric_critic_remembers_the_privileged_part_the_actor_never_reads(
    regime, style
):
    from guided_rl.algos.asymmetric import FilteredTake, TakeExtractor
    from guided_rl.algos.baselines import update_obs_filters

    cfg = TrainConfig(
        task=ROCK, algo="recurrentppo", regime=regime, steps=256, n_envs=2,
        algo_kwargs={"n_steps": 64, "batch_size": 32, "n_epochs": 1, "baseline_style": style},
    )  # fmt: skip
    venv, model, *_ = build(cfg)
    policy = model.policy
    actor_size = venv.get_attr("actor_size")[0]
    rng = np.random.default_rng(0)
    first = venv.reset()[:1]
    extractors = (policy.features_extractor, policy.vf_features_extractor)
    if style == "baselines":  # behind ppo2's VecNormalize: filtered, then each part taken
        assert all(type(e) is FilteredTake for e in extractors)
        seen = rng.normal(3.0, 2.0, size=(50, first.shape[1])).astype(np.float32)
        update_obs_filters(policy, th.as_tensor(seen))  # statistics far from (0, 1)
        assert not th.allclose(policy.features_extractor.mean, th.zeros(1, dtype=th.float64))
    else:
        assert all(type(e) is TakeExtractor for e in extractors)
    later = first.copy()
    later[:, :actor_size] = rng.normal(size=(1, actor_size))  # the same privileged part after

    def step(obs, state=None):
        """(action parameters, value, LSTM state) after one step from ``state``."""
        starts = th.tensor([state is None], dtype=th.float32)
        if state is None:
            zeros = th.zeros(policy.lstm_hidden_state_shape)
            state = type(model._last_lstm_states)((zeros, zeros), (zeros, zeros))
        obs_t = th.as_tensor(obs)
        with th.no_grad():
            _, value, _, new_state = policy(obs_t, state, starts, deterministic=True)
            dist, _ = policy.get_distribution(obs_t, state.pi, starts)
        return dist.distribution.logits.numpy(), value.numpy(), new_state

    _, _, after_first = step(first)
    privileged = first.copy()
    privileged[:, actor_size:] += rng.normal(size=(1, first.shape[1] - actor_size))
    _, _, after_privileged = step(privileged)
    # The actor's memory holds nothing of the critic's part, the critic's memory does.
    th.testing.assert_close(after_privileged.pi[0], after_first.pi[0], rtol=0, atol=0)
    assert not th.allclose(after_privileged.vf[0], after_first.vf[0])
    logits, value, _ = step(later, after_first)
    logits2, value2, _ = step(later, after_privileged)
    np.testing.assert_array_equal(logits2, logits)
    assert not np.allclose(value2, value), "the critic must remember the privileged part"
    assert policy.lstm_critic.input_size == policy.vf_features_extractor.features_dim
    assert policy.lstm_actor.input_size == actor_size
    venv.close()


# --------------------------------------------------------------------------- distill (DAgger)
@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    out = tmp_path_factory.mktemp("teacher") / "full"
    argv = [
        "train", "--task", ROCK, "--algo", "trpo", "--regime", "full", "--steps", "512",
        "--set", "n_steps=128", "--no-progress", "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    return out


class ConstantTeacher:
    """Always action 2; checks that it is shown the full history (flag 1 in its newest frame)."""

    def __init__(self, frame_size):
        self.frame_size, self.calls = frame_size, 0

    def predict(self, obs, deterministic=False):
        assert deterministic and (obs[:, 0] == 1).all(), "the teacher reads the full history"
        self.calls += 1
        return np.full(len(obs), 2), None


def distill_config(teacher, **algo_kwargs):
    return TrainConfig(
        task=ROCK, algo="trpo", regime="distill", teacher=str(teacher), steps=512, n_envs=2,
        algo_kwargs={"n_steps": 64, **algo_kwargs},
    )  # fmt: skip


@pytest.mark.parametrize("beta_decay, teacher_share", [(0.0, (0.0, 0.4)), (0.5, (0.35, 0.8))])
def test_dagger_mixes_teacher_and_student_actions_and_labels_every_state_with_the_teacher(
    teacher, beta_decay, teacher_share
):
    # A student that barely learns (lr 1e-9) acts nearly uniformly over RockSample's 9 actions.
    venv, model, *_ = build(distill_config(teacher, beta_decay=beta_decay, learning_rate=1e-9))
    frame = venv.get_attr("history")[0].frame_size
    model._teacher_model = ConstantTeacher(frame)
    model.learn(64 * 2)  # iteration 0: beta = 1, the teacher's rollouts
    assert (model.rollout_buffer.actions == 2).all()
    model.learn(64 * 2, reset_num_timesteps=False)  # iteration 1: beta = beta_decay
    share = float((model.rollout_buffer.actions == 2).mean())
    assert teacher_share[0] <= share <= teacher_share[1]
    data = model.replay_buffer
    assert len(data) == 2 * 64 * 2 and (data.actions[: len(data)] == 2).all()
    actor_size = venv.get_attr("actor_size")[0]
    assert data.observations.shape[1] == actor_size  # the student's part only
    assert (data.observations[: len(data), 0] == 0).all()  # partial histories (flag 0)
    venv.close()


def test_the_student_reads_its_inputs_through_a_running_filter(teacher):
    """Like the teachers grl trains, the student normalises its inputs: a filter updated
    once per iteration from that iteration's rollout, saved with the model."""
    from guided_rl.algos.baselines import RunningObsFilter

    venv, model, *_ = build(distill_config(teacher))
    model._teacher_model = ConstantTeacher(venv.get_attr("history")[0].frame_size)
    model.learn(64 * 2 * 2)
    filt = model.policy.features_extractor
    assert isinstance(filt, RunningObsFilter) and filt.clip == 5.0
    assert float(filt.obs_count) == pytest.approx(1e-2 + 2 * 64 * 2)
    rollout = model.rollout_buffer.observations.reshape(-1, filt.mean.numel())
    assert filt.mean.numpy()[0] == pytest.approx(0.0)  # flag 0 in every student's sample
    assert np.isfinite(filt.mean.numpy()).all() and rollout.shape[0] == 128
    venv.close()


def test_the_student_fits_the_teachers_labels(teacher):
    venv, model, *_ = build(distill_config(teacher))
    model._teacher_model = ConstantTeacher(venv.get_attr("history")[0].frame_size)
    model.learn(64 * 2)
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert (action == 2).all(), "after one fit the student acts like its teacher"
    venv.close()


def test_the_imitation_bound_is_the_share_of_labels_the_best_policy_of_the_inputs_matches():
    from guided_rl.algos.distill import imitation_bound

    inputs = np.array([[0, 0], [0, 0], [0, 0], [1, 0], [1, 0], [0, 1]], np.float32)
    # input [0, 0] has labels 1, 1, 2: at best 2 of 3; [1, 0] 3, 3; [0, 1] 0
    assert imitation_bound(inputs, np.array([1, 1, 2, 3, 3, 0])) == (5 / 6, 3)
    # labels that follow the input alone can all be matched
    assert imitation_bound(inputs, np.array([4, 4, 4, 3, 3, 0])) == (1.0, 3)
    # labels that follow a bit the inputs lack: at best half of them
    hidden = np.tile([0, 1], 50)
    assert imitation_bound(np.zeros((100, 3)), hidden) == (0.5, 1)


class CoinTeacher:
    """Acts on a coin the student never sees: its labels of one history disagree."""

    def __init__(self):
        self.rng = np.random.default_rng(0)

    def predict(self, obs, deterministic=False):
        return self.rng.integers(0, 2, len(obs)), None


@pytest.mark.parametrize("teacher_model, bounded", [("constant", False), ("coin", True)])
def test_dagger_logs_how_much_of_its_teacher_a_partial_history_student_can_match(
    teacher, teacher_model, bounded
):
    venv, model, *_ = build(distill_config(teacher, imitation_bound_every=1))
    frame = venv.get_attr("history")[0].frame_size
    model._teacher_model = ConstantTeacher(frame) if teacher_model == "constant" else CoinTeacher()
    model.learn(64 * 2 * 3)
    model.train()  # one more fit, its logs not yet written out
    logged = model.logger.name_to_value
    share, inputs = logged["distill/imitation_bound"], logged["distill/distinct_inputs"]
    data = model.replay_buffer
    assert 1 < inputs < len(data)  # histories repeat (each episode starts from the same one)
    assert (share < 1.0) == bounded and (share > 0.5 if bounded else share == 1.0)
    venv.close()


def test_the_fit_on_features_computed_once_gives_the_student_of_the_per_minibatch_fit(teacher):
    """The fit filters the whole dataset once and steps Adam over all parameters in one call;
    the student must be the one that filtering each minibatch and SB3's single-tensor Adam give,
    bit for bit."""
    students = []
    for per_minibatch in (False, True):
        venv, model, *_ = build(distill_config(teacher))
        model._teacher_model = ConstantTeacher(venv.get_attr("history")[0].frame_size)
        model.learn(64 * 2)  # a dataset of 256 rows, one fit
        n = len(model.replay_buffer)
        assert model._fit_features(n).shape == (n, model.observation_space.shape[0])
        if per_minibatch:
            model._fit_features = lambda n: None
            for group in model.policy.optimizer.param_groups:
                group["foreach"] = None  # PyTorch's CPU default: parameter by parameter
        else:
            assert all(group["foreach"] for group in model.policy.optimizer.param_groups)
        before = model.policy.action_net.weight.detach().clone()
        np.random.seed(7)
        model.train()
        assert not th.equal(model.policy.action_net.weight, before), "the fit moved the student"
        students.append(model.policy.state_dict())
        venv.close()
    fast, slow = students
    for name in slow:
        assert th.equal(fast[name], slow[name]), name


def test_a_distilled_student_plays_test_episodes_alone(tmp_path, teacher):
    import guided_rl
    from guided_rl.experiments.evaluation import episode_results

    out = tmp_path / "student"
    argv = [
        "train", "--task", ROCK, "--algo", "trpo", "--regime", "distill", "--teacher",
        str(teacher), "--steps", "256", "--set", "n_steps=128", "--no-progress", "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["teacher_steps"] == 512  # the teacher's steps count in the budget
    run = guided_rl.load(out)

    class NoTeacher:
        def predict(self, *args, **kwargs):
            raise AssertionError("a teacher's action reached a test episode")

    run.model._teacher_model = NoTeacher()
    env = run.make_env()
    obs, _ = env.reset(seed=0)
    assert not obs[env.get_wrapper_attr("actor_size") :].any()
    assert len(episode_results(run.model, env, 2, False, seed=0)["return"]) == 2


@pytest.mark.parametrize("beta_decay, flagged", [(1.0, True), (0.0, False)])
def test_a_report_flags_training_episodes_a_teacher_played(tmp_path, teacher, beta_decay, flagged):
    """beta_decay=1 is behaviour cloning: the teacher plays every training episode, so their
    last-40 score is the teacher's. episodes.csv says so (full_share: the teacher's share of
    the steps), and the report warns instead of passing it off as the student's."""
    from guided_rl.analysis import build_report

    out = tmp_path / "student"
    argv = [
        "train", "--task", ROCK, "--algo", "trpo", "--regime", "distill", "--teacher",
        str(teacher), "--steps", "512", "--set", "n_steps=128", "--set",
        f"beta_decay={beta_decay}", "--no-progress", "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    shares = pd.read_csv(out / "episodes.csv")["full_share"]
    assert shares.iloc[0] == 1.0  # beta = beta_decay**0 = 1: iteration 0 is the teacher's
    assert (shares.tail(40) == (1.0 if flagged else 0.0)).all()
    # progress.csv says the same per iteration: iteration 0 all the teacher's, then beta_decay**i
    per_iteration = pd.read_csv(out / "progress.csv").groupby("iteration")["full_share"].first()
    assert per_iteration.iloc[0] == 1.0
    assert (per_iteration.iloc[1:] == (1.0 if flagged else 0.0)).all()
    text = build_report([out], tmp_path / "report", n_boot=20).read_text()
    warning = "⚠ TRPO-distill partial: the last 40 training episodes of 1 of 1 seeds used the full"
    assert (warning in text) == flagged
    # and so does a report that knows the run only from that report's runs.csv
    again = build_report(
        [], tmp_path / "again", n_boot=20, earlier=[tmp_path / "report" / "runs.csv"]
    )
    assert (warning in again.read_text()) == flagged


def test_distill_has_no_recurrent_student(tmp_path, teacher, capsys):
    out = tmp_path / "student"
    argv = ["train", "--task", ROCK, "--algo", "recurrentppo", "--regime", "distill",
            "--teacher", str(teacher), "--steps", "512", "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the distill regime has no recurrentppo student" in err[0]
    assert not out.exists()


def test_distill_checks_its_teacher_before_anything_is_written(tmp_path, teacher, capsys):
    base = ["train", "--task", ROCK, "--algo", "trpo", "--regime", "distill"]
    partial = tmp_path / "partial"
    argv = ["train", "--task", ROCK, "--algo", "trpo", "--regime", "partial", "--steps", "128",
            "--set", "n_steps=64", "--no-progress", "--out", str(partial)]  # fmt: skip
    assert main(argv) == 0
    for extra, message in (
        ([], "needs a teacher: --teacher RUN"),
        (["--teacher-steps", "0"], "teacher_steps must be a positive integer"),
        (["--teacher", str(teacher), "--teacher-steps", "64"], "not both"),
        (["--teacher", str(partial)], "regime 'partial'"),
        (["--teacher", str(teacher), "--history-length", "3"], "history"),
        (["--teacher", str(teacher), "--env-set", "start=[0,1]"], "env_kwargs {} (the student's"),
        (["--teacher", str(tmp_path / "nowhere")], "not a run folder"),
    ):
        out = tmp_path / "x"
        assert main([*base, *extra, "--out", str(out)]) == 2
        assert message in capsys.readouterr().err
        assert not out.exists()
    assert main([*base[:-1], "partial", "--teacher", str(teacher), "--out", str(out)]) == 2
    assert "--teacher applies to the distill regime" in capsys.readouterr().err
    assert main([*base[:-1], "partial", "--teacher-steps", "64", "--out", str(out)]) == 2
    assert "--teacher-steps applies to the distill regime" in capsys.readouterr().err
    assert not out.exists()


def test_a_student_trains_its_own_teacher_first_and_a_restart_reuses_it(tmp_path):
    from guided_rl.analysis.runs import find_runs
    from guided_rl.experiments.lock import RunLock
    from guided_rl.experiments.train import TEACHER_FOLDER, own_teacher, train

    def argv(out):
        return [
            "train", "--task", ROCK, "--algo", "trpo", "--regime", "distill", "--teacher-steps",
            "256", "--steps", "256", "--set", "n_steps=64", "--set", "beta_decay=0.25",
            "--n-envs", "2", "--no-progress", "--out", str(out),
        ]  # fmt: skip

    once = tmp_path / "once"
    assert main(argv(once)) == 0
    teacher = TrainConfig.load(once / TEACHER_FOLDER / "config.json")
    assert (teacher.regime, teacher.steps, teacher.teacher) == ("full", 256, None)
    assert teacher.algo_kwargs == {"n_steps": 64}  # the batch, not DAgger's beta_decay
    assert json.loads((once / "summary.json").read_text())["teacher_steps"] == 256
    runs = load_runs(once).runs
    assert len(runs) == 1 and runs["regime"].tolist() == ["distill"]  # not its teacher
    assert runs["budget"].tolist() == [512] and runs["steps"].tolist() == [512.0]

    # Killed after the teacher finished: the restart trains the student from the same teacher.
    twice = tmp_path / "twice"
    cfg = TrainConfig.load(once / "config.json")
    with RunLock(twice):  # as the student holds its folder while its teacher trains
        train(own_teacher(cfg), twice / TEACHER_FOLDER)
    assert find_runs(tmp_path) == [once.resolve()], "a student's teacher is no run of its own"
    finished = (twice / TEACHER_FOLDER / "summary.json").stat().st_mtime_ns
    assert main(argv(twice)) == 0
    assert (twice / TEACHER_FOLDER / "summary.json").stat().st_mtime_ns == finished
    for name in ("episodes.csv", "progress.csv"):
        assert (twice / name).read_text() == (once / name).read_text()


def test_a_students_own_teacher_gets_its_algorithms_parameters_and_the_student_dagger_s():
    from guided_rl.experiments.train import own_teacher

    cfg = TrainConfig(
        task=ROCK, algo="copos", regime="distill", teacher_steps=128, steps=128, n_envs=2,
        algo_kwargs={"n_steps": 64, "mode": "safe", "beta_decay": 0.25, "learning_rate": 0.01},
    )  # fmt: skip
    assert own_teacher(cfg).algo_kwargs == {"n_steps": 64, "mode": "safe"}
    _, model, *_ = build(cfg)  # the student takes no COPOS mode
    assert (model.beta_decay, model.n_steps, model.learning_rate) == (0.25, 64, 0.01)
    build(own_teacher(cfg))
    with pytest.raises(ValueError, match="no parameter 'mode'"):
        build(dataclasses.replace(cfg, teacher_steps=None, teacher="runs/t"))


def test_a_copos_student_trains_its_own_safe_mode_teacher_end_to_end(tmp_path):
    """The methods preset's distill cell (COPOS in safe mode, its own teacher): the teacher
    trains with ``mode``, the student without it, and the run finishes (it once failed once
    its teacher was trained: the student was built with the teacher's ``mode``)."""
    from guided_rl.experiments.train import TEACHER_FOLDER

    out = tmp_path / "student"
    argv = [
        "train", "--task", ROCK, "--algo", "copos", "--regime", "distill", "--teacher-steps",
        "128", "--steps", "128", "--set", "n_steps=64", "--set", "mode=safe", "--n-envs", "2",
        "--no-progress", "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    assert TrainConfig.load(out / TEACHER_FOLDER / "config.json").algo_kwargs["mode"] == "safe"
    assert json.loads((out / "summary.json").read_text())["teacher_steps"] == 128


def test_a_preset_student_of_a_trained_teacher_takes_no_teacher_only_parameter():
    from guided_rl.experiments.presets import get_preset

    def distill(**teacher):
        (config,) = get_preset("methods").runs(
            seeds=1, tasks=["Hopper-POMDP"], algos=["copos"], regimes=["distill"], **teacher
        )
        return config

    taught = distill(teacher="runs/t/{task}/seed{seed}")
    assert taught.teacher == "runs/t/Hopper-POMDP/seed0" and "mode" not in taught.algo_kwargs
    assert taught.algo_kwargs["n_steps"] == 400  # the batch is the student's too
    own = distill()
    assert own.teacher_steps == own.steps and own.algo_kwargs["mode"] == "safe"  # its teacher's
    build(taught)  # the student builds (its teacher is loaded when first needed)


def test_the_methods_preset_compares_every_method_on_the_thesis_cells():
    from guided_rl.experiments.presets import COMPARED_METHODS, get_preset

    runs = get_preset("methods").runs(seeds=1)
    for task in (ROCK, HOPPER, "guided_rl/LunarLander-POMDP-v0"):
        cells = {(c.algo, c.regime) for c in runs if c.task == task}
        assert cells == {("copos", m) for m in COMPARED_METHODS} | {
            ("recurrentppo", "partial"), ("recurrentppo", "guided"),
        }  # fmt: skip
        distill = next(c for c in runs if c.task == task and c.regime == "distill")
        partial = next(
            c for c in runs if c.task == task and c.regime == "partial" and c.algo == "copos"
        )
        assert distill.steps + distill.teacher_steps == partial.steps  # the same budget
    # Its partial cells are the thesis tables' cells (a sweep into one folder reuses them).
    for table, task in (("table4.6", ROCK), ("table4.5", HOPPER)):
        thesis = get_preset(table).runs(seeds=1, tasks=[task], algos=["copos"], regimes=["partial"])
        mine = [c for c in runs if c.task == task and c.algo == "copos" and c.regime == "partial"]
        assert mine == thesis


def test_a_preset_gives_distill_runs_their_teachers_share_of_the_budget():
    from guided_rl.experiments.presets import get_preset

    configs = get_preset("table4.6").runs(
        seeds=1, tasks=["RockSample-4-4"], algos=["trpo"], regimes=["partial", "distill"],
        teacher_share=0.25, steps_scale=1e-3,
    )  # fmt: skip
    steps = {c.regime: (c.steps, c.teacher_steps) for c in configs}
    assert steps == {"partial": (3000, None), "distill": (2250, 750)}
    with pytest.raises(ValueError, match="strictly between 0 and 1"):
        get_preset("table4.6").runs(seeds=1, regimes=["distill"], teacher_share=1.0)


def test_a_sweep_gives_each_student_seed_its_own_teacher(tmp_path, capsys):
    from guided_rl.experiments.sweep import plan

    teachers = tmp_path / "teachers"
    for seed in (0, 1):
        argv = [
            "train", "--task", ROCK, "--algo", "trpo", "--regime", "full", "--steps", "128",
            "--seed", str(seed), "--set", "n_steps=64", "--no-progress",
            "--out", str(teachers / f"seed{seed}"),
        ]  # fmt: skip
        assert main(argv) == 0
    from guided_rl.experiments.presets import get_preset

    template = str(teachers / "seed{seed}")
    configs = get_preset("table4.6").runs(
        seeds=2, tasks=["RockSample-4-4"], algos=["trpo"], regimes=["partial", "distill"],
        teacher=template, steps_scale=1e-4,
    )  # fmt: skip
    students = [c for c in configs if c.regime == "distill"]
    assert [c.teacher for c in students] == [str(teachers / "seed0"), str(teachers / "seed1")]
    assert all(c.teacher is None for c in configs if c.regime == "partial")
    plan(configs, tmp_path / "sweep")  # every teacher checked before anything starts
    argv = [
        "sweep", "--preset", "table4.6", "--task", "RockSample-4-4", "--algo", "trpo",
        "--regime", "distill", "--seeds", "3", "--teacher", template, "--dry-run", "--no-cost",
        "--out", str(tmp_path / "s"),
    ]  # fmt: skip
    assert main(argv) == 2  # seed 2 has no teacher
    assert "seed2" in capsys.readouterr().err


def test_a_demonstration_set_pickles_its_filled_rows_only_and_comes_back_whole():
    import pickle

    from guided_rl.algos.distill import DemonstrationSet

    data = DemonstrationSet(10_000, 130, (3,), discrete=False)
    data.add(np.ones((5, 130), np.float32), np.full((5, 3), 2.0, np.float32))
    blob = pickle.dumps(data)
    assert len(blob) < 20_000  # not the 10,000 x 130 floats of the whole set
    back = pickle.loads(blob)
    assert back.observations.shape == (10_000, 130) and len(back) == 5
    np.testing.assert_array_equal(back.observations, data.observations)
    np.testing.assert_array_equal(back.actions, data.actions)
    back.add(np.zeros((2, 130), np.float32), np.zeros((2, 3), np.float32))
    assert len(back) == 7
    full = DemonstrationSet(4, 2, (), discrete=True)
    full.add(np.arange(12, dtype=np.float32).reshape(6, 2), np.arange(6))
    again = pickle.loads(pickle.dumps(full))  # a full set, wrapped around: all of it
    np.testing.assert_array_equal(again.observations, full.observations)
    assert again.pos == full.pos == 2 and len(again) == 4
