"""Masked MuJoCo tasks (thesis table 4.2): hidden dims of the observation are 0.

Each task is :class:`~guided_rl.wrappers.partial.MaskedObservation` around the Gymnasium env,
built by :func:`make_mujoco_task` (the registered entry point)::

    env = gym.make("guided_rl/Hopper-POMDP-v0")               # Hopper-v5, dims 2-6 hidden
    env = gym.make("guided_rl/Hopper-POMDP-v0", version="v4")  # Hopper-v4, the v2 layout

Observation: the partial view (hidden dims set to ``fill``, 0 by default); ``info["full_obs"]``:
the base env's observation, bit-identical to ``gym.make("<Task>-<version>")`` under the same
seed and actions, like rewards and termination. Time limit: the base's (1000 steps, Reacher 50),
applied once by the registered id (the base inside is built without its own ``TimeLimit``).
The wrapper's ``hidden_indices`` lists the hidden dims.

Known v2 -> v5 differences that move returns (documented, not patched): Hopper and Walker2d no
longer pay the healthy bonus on the terminating step (-1 per terminated episode), IDP likewise
(-10), Walker2d-v5 gives both feet friction 1.9, Reacher-v5 computes its reward after the step.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator

from guided_rl.wrappers.partial import MaskedObservation

__all__ = ["MUJOCO_MASKS", "MUJOCO_TASKS", "make_mujoco_task", "mujoco_hidden_indices"]

#: Hidden dims (inclusive ranges, 0-indexed) per task and Gymnasium version (thesis table 4.2).
#: v5 drops dims for IDP (11 -> 9) and Reacher (11 -> 10), so their masks differ.
MUJOCO_MASKS: dict[str, dict[str, tuple[int, int]]] = {
    # 6 joint angles, x and z velocity
    "HalfCheetah": {"v5": (2, 9), "v4": (2, 9)},
    # thigh, leg, foot angle, x and z velocity
    "Hopper": {"v5": (2, 6), "v4": (2, 6)},
    # cart x, sin th1, sin th2, cos th1 (the code's mask; the thesis text describes it loosely)
    "InvertedDoublePendulum": {"v5": (0, 3), "v4": (0, 3)},
    # target x, y, both joint velocities, fingertip-target distance (v4 has a 3-D distance)
    "Reacher": {"v5": (4, 9), "v4": (4, 10)},
    # both joint angles, tip x and y velocity, tip angular velocity
    "Swimmer": {"v5": (1, 5), "v4": (1, 5)},
    # x and z velocity, torso and right-leg angular velocities
    "Walker2d": {"v5": (8, 13), "v4": (8, 13)},
}

#: Task names in registration order.
MUJOCO_TASKS: tuple[str, ...] = tuple(MUJOCO_MASKS)


def mujoco_hidden_indices(task: str, version: str = "v5") -> tuple[int, ...]:
    """The hidden dims of ``task`` for Gymnasium ``version`` ("v5" or "v4").

    Raises:
        ValueError: for an unknown task or version.
    """
    if task not in MUJOCO_MASKS:
        raise ValueError(f"unknown MuJoCo task {task!r}; known: {', '.join(MUJOCO_TASKS)}")
    masks = MUJOCO_MASKS[task]
    if version not in masks:
        raise ValueError(
            f"version must be one of {sorted(masks)} for {task} (masks are defined per version), "
            f"got {version!r}"
        )
    start, stop = masks[version]
    return tuple(range(start, stop + 1))


@cache
def _default_shape(task: str, version: str) -> tuple[int, ...]:
    """Observation shape of ``<task>-<version>`` with its default options (built once)."""
    spec = gym.spec(f"{task}-{version}")
    default = load_env_creator(spec.entry_point)(**spec.kwargs)
    shape = default.observation_space.shape
    default.close()
    return shape


def _check_layout(task: str, version: str, base: gym.Env, kwargs: dict) -> None:
    """The mask is defined for the default observation layout: an option that changes it
    (``exclude_current_positions_from_observation=False``, ...) would hide the wrong dims."""
    if not set(kwargs) - {"render_mode"}:
        return
    expected = _default_shape(task, version)
    if base.observation_space.shape != expected:
        base.close()
        raise ValueError(
            f"{task}-{version} with {kwargs} observes {base.observation_space.shape[0]} dims, "
            f"not the {expected[0]} its mask (thesis table 4.2) is defined for: options that "
            "change the observation layout are not supported"
        )


def make_mujoco_task(
    task: str, version: str = "v5", fill: float = 0.0, **kwargs: Any
) -> MaskedObservation:
    """Build the masked MuJoCo task ``task`` on ``<task>-<version>``.

    Args:
        task: one of :data:`MUJOCO_TASKS` (e.g. ``"Hopper"``).
        version: ``"v5"`` (default) or ``"v4"`` (the v2 layouts and reward quirks of the thesis).
        fill: value of the hidden dims (0.0).
        **kwargs: passed to the Gymnasium env (``render_mode``, ``frame_skip``, ...).

    Returns:
        ``MaskedObservation(base, hidden)``, whose ``hidden_indices`` are the task's mask.
    """
    hidden = mujoco_hidden_indices(task, version)
    base_spec = gym.spec(f"{task}-{version}")
    # Built from the spec's entry point, not gym.make: the registered id adds the only TimeLimit
    # (and the checker / order wrappers), so they are not stacked twice.
    base = load_env_creator(base_spec.entry_point)(**{**base_spec.kwargs, **kwargs})
    _check_layout(task, version, base, kwargs)
    # A flat list keeps the wrapper's recorded kwargs equal after an EnvSpec JSON round trip.
    return MaskedObservation(base, hidden=list(hidden), fill=fill)
