"""``grl record RUN --out FILE``: episodes of a trained policy as a GIF or MP4.

Frames come from the task's own ``rgb_array`` renderer, which shows what the agent does not
see: RockSample colours every rock by its true quality, LunarLander-POMDP draws its blind
band, the MuJoCo tasks render the full body (headless through ``MUJOCO_GL=egl``, set here
unless the user chose a backend). A strip under each frame gives the episode, the step, the
return so far and whether the agent's view is partial. Encoding is imageio's (GIF through
Pillow; MP4 needs the ``imageio-ffmpeg`` plugin).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from guided_rl.experiments.loading import LoadedRun

FORMATS = (".gif", ".mp4")


def check_output(path: Path) -> None:
    """A one-line error for an output the encoders cannot write, before anything is rendered."""
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"--out {path}: write a .gif or an .mp4 file")
    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError(
                "--out *.mp4 needs the imageio-ffmpeg plugin (pip install imageio-ffmpeg); "
                ".gif needs nothing more"
            ) from None
    if not path.parent.exists():
        raise ValueError(f"--out {path}: folder {path.parent} does not exist")


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    height, width = frame.shape[:2]
    image = Image.new("RGB", (width, height + 18), (255, 255, 255))
    image.paste(Image.fromarray(np.ascontiguousarray(frame[..., :3])), (0, 0))
    ImageDraw.Draw(image).text((4, height + 3), text, fill=(0, 0, 0))
    return np.asarray(image)


def record_frames(
    run: LoadedRun,
    episodes: int = 1,
    view: str = "test",
    deterministic: bool = True,
    seed: int | None = None,
    max_steps: int = 1000,
) -> tuple[list[np.ndarray], list[float], float]:
    """Render ``episodes`` episodes of the run's policy; returns the frames, the returns and the
    task's own frame rate."""
    from guided_rl.experiments.evaluation import evaluation_seed, seed_policy_sampling

    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"--episodes must be a positive integer, got {episodes!r}")
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless MuJoCo; a user's choice wins
    first = evaluation_seed(run.config.seed) if seed is None else seed
    seed_policy_sampling(first)
    env = run.make_env(view, render_mode="rgb_array")
    partial = view == "partial" or (view == "test" and run.config.regime != "full")
    memory = {"state": None, "episode_start": np.ones(1, bool)}  # a recurrent policy's
    shown = "partial view" if partial else "full view"
    frames: list[np.ndarray] = []
    returns: list[float] = []
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=first + episode)
            total, step, done = 0.0, 0, False
            memory["state"], memory["episode_start"] = None, np.ones(1, bool)
            frames.append(_caption(env.render(), f"ep {episode} step 0 return 0.0 ({shown})"))
            while not done and step < max_steps:
                action, memory["state"] = run.model.predict(
                    obs, deterministic=deterministic, **memory
                )
                memory["episode_start"] = np.zeros(1, bool)
                obs, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                step += 1
                done = terminated or truncated
                text = f"ep {episode} step {step} return {total:.1f} ({shown})"
                frames.append(_caption(env.render(), text))
            returns.append(total)
        fps = float(env.unwrapped.metadata.get("render_fps") or 30)
    finally:
        env.close()
    return frames, returns, fps


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> None:
    """Encode ``frames`` (same size, uint8 RGB) as a GIF or MP4 with imageio."""
    import imageio.v3 as iio

    if path.suffix.lower() == ".gif":
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    else:
        iio.imwrite(path, np.stack(frames), extension=".mp4", fps=fps)


def record(
    run: LoadedRun, out: str | Path, fps: float | None = None, **options: Any
) -> dict[str, Any]:
    """Render episodes of ``run`` into ``out`` (``.gif``/``.mp4``); returns what was written."""
    path = Path(out)
    check_output(path)
    frames, returns, task_fps = record_frames(run, **options)
    fps = task_fps if fps is None else fps
    write_video(frames, path, fps)
    return {"file": str(path), "frames": len(frames), "returns": returns, "fps": fps}
