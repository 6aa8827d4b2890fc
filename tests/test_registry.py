"""One registry per concept: every task's id, defaults and report name in one place."""

import json

import gymnasium as gym

import guided_rl
from guided_rl.analysis.runs import load_thesis_results, thesis_task
from guided_rl.cli import main
from guided_rl.envs.mujoco import MUJOCO_TASKS
from guided_rl.envs.registry import GENERIC_DEFAULTS, TASKS
from guided_rl.envs.registry import MUJOCO_TASKS as REGISTRY_MUJOCO
from guided_rl.experiments.tasks import task_defaults


def test_every_registered_task_is_a_gymnasium_id_with_its_time_limit():
    assert set(guided_rl.TASK_IDS) == set(TASKS)
    for task in TASKS.values():
        spec = gym.spec(task.id)
        assert spec.max_episode_steps == task.max_episode_steps
        assert spec.kwargs == task.kwargs
        assert task_defaults(task.id) is task.defaults
    assert REGISTRY_MUJOCO == MUJOCO_TASKS


def test_report_names_are_the_thesiss_task_names():
    thesis = set(load_thesis_results()["task"])
    names = {thesis_task(task_id) for task_id in TASKS}
    assert thesis <= names, thesis - names
    assert thesis_task("acme/Foo-v0") == "acme/Foo"


def test_a_task_outside_the_registry_trains_on_generic_defaults_and_says_so(tmp_path):
    out = tmp_path / "run"
    argv = [
        "train", "--task", "Pendulum-v1", "--noise", "0.1", "--algo", "trpo", "--regime",
        "guided", "--steps", "256", "--set", "n_steps=128", "--no-progress", "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    meta = json.loads((out / "config.json").read_text())["_meta"]
    assert meta["task_defaults"] == "generic"
    assert meta["history"]["length"] == GENERIC_DEFAULTS.history_length
    assert meta["method"]["actor"] == "guided"
    assert task_defaults("Pendulum-v1") is GENERIC_DEFAULTS


def test_grl_tasks_and_grl_methods_list_the_registries(capsys):
    from guided_rl.methods import METHODS

    assert main(["tasks"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(TASKS)
    assert main(["methods"]) == 0
    text = capsys.readouterr().out
    assert all(f"{name} " in text for name in METHODS)
