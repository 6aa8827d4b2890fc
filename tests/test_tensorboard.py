"""``grl train --tensorboard`` leaves event files TensorBoard reads back, with SB3's and grl's
own scalars; an option SB3 would take but grl replaces is an error, never silently ignored."""

from __future__ import annotations

import pytest

from guided_rl.cli import main

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

ARGS = [
    "train",
    "--task",
    "guided_rl/RockSample-4-4-v0",
    "--algo",
    "copos",
    "--regime",
    "guided",
    "--steps",
    "2000",
    "--set",
    "n_steps=250",
    "--n-envs",
    "2",
    "--eval-interval",
    "1000",
    "--eval-episodes",
    "2",
]


def test_event_files_hold_sb3_and_grl_scalars(tmp_path):
    out = tmp_path / "run"
    assert main([*ARGS, "--tensorboard", "--out", str(out)]) == 0
    events = EventAccumulator(str(out / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    expected = {
        "grl/p_full",
        "grl/full_share",
        "grl/last40_return",
        "grl/last40_discounted_return",
        "guidance/p_full",
        "eval/deterministic_return",
        "rollout/policy_entropy",
        "train/kl",
    }
    assert expected <= tags, expected - tags
    p_full = [e.value for e in events.Scalars("grl/p_full")]
    assert p_full[0] == 1.0 and p_full[-1] == 0.0  # the schedule, withdrawn by mid-training
    assert [e.step for e in events.Scalars("grl/p_full")] == list(range(500, 2001, 500))


def test_without_the_flag_no_events(tmp_path):
    out = tmp_path / "run"
    assert main([*ARGS, "--out", str(out)]) == 0
    assert not (out / "tensorboard").exists()


@pytest.mark.parametrize("key, hint", [("tensorboard_log", "--tensorboard"), ("seed", "--seed")])
def test_keywords_grl_sets_are_errors(tmp_path, capsys, key, hint):
    out = tmp_path / "run"
    assert main([*ARGS, "--set", f"{key}=x", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{key} is set by grl" in err and hint in err and err.count("\n") == 1
    assert not out.exists()
