"""``grl record`` writes a non-empty GIF of a trained policy whose frames show the task, one
test per task family (RockSample, LunarLander, MuJoCo), and refuses outputs it cannot write."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np

from guided_rl.cli import main

TASKS = {
    "rocksample": ("guided_rl/RockSample-4-4-v0", ["--set", "n_steps=250"]),
    "lunarlander": ("guided_rl/LunarLander-POMDP-v0", ["--set", "n_steps=250"]),
    "mujoco": ("guided_rl/Hopper-POMDP-v0", ["--set", "n_steps=250"]),
}


def _trained(tmp_path, family):
    task, extra = TASKS[family]
    out = tmp_path / family
    argv = [
        "train",
        "--task",
        task,
        "--algo",
        "trpo",
        "--regime",
        "guided",
        "--steps",
        "1000",
        "--n-envs",
        "2",
        "--eval-episodes",
        "1",
        *extra,
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    return out


def _frames(tmp_path, family, capsys, *extra):
    run = _trained(tmp_path, family)
    gif = tmp_path / f"{family}.gif"
    assert main(["record", str(run), "--out", str(gif), "--max-steps", "40", *extra]) == 0
    assert "frames, returns" in capsys.readouterr().out
    frames = iio.imread(gif, index=None)
    assert frames.ndim == 4 and frames.shape[0] >= 2 and frames.shape[-1] == 3
    return frames


def _has_colour(frame, rgb, tolerance=30):
    return (np.abs(frame.astype(int) - rgb).max(axis=-1) < tolerance).mean() > 0.002


def test_rocksample_frames_show_rocks_by_true_quality_and_the_rover(tmp_path, capsys):
    first = _frames(tmp_path, "rocksample", capsys)[0]
    assert _has_colour(first, (60, 170, 75)) and _has_colour(first, (40, 90, 220))
    assert _has_colour(first, (205, 60, 50))  # seed 10000's layout holds a bad rock


def test_lunarlander_frames_show_the_blind_band(tmp_path, capsys):
    frames = _frames(tmp_path, "lunarlander", capsys)
    band_rows = (np.abs(frames[0].astype(int) - 64).max(axis=-1) < 8).mean(axis=1) > 0.9
    assert band_rows.sum() > 50  # a grey band across the sky


def test_mujoco_frames_render_the_body_headless(tmp_path, capsys):
    frames = _frames(tmp_path, "mujoco", capsys)
    assert frames[0].std() > 20  # a scene, not a blank image
    assert np.abs(frames[-1].astype(int) - frames[0]).mean() > 0.5  # the body moved


def test_outputs_it_cannot_write_are_one_line_errors(tmp_path, capsys):
    assert main(["record", str(tmp_path), "--out", str(tmp_path / "x.avi")]) == 2
    assert "write a .gif or an .mp4 file" in capsys.readouterr().err
    assert main(["record", str(tmp_path), "--out", str(tmp_path / "no" / "x.gif")]) == 2
    assert "does not exist" in capsys.readouterr().err
