"""The thesis's tasks, registered with Gymnasium under the ``guided_rl/`` namespace.

Every task returns the **partial view** from ``reset``/``step`` (``gym.make(id)`` is the POMDP)
and the full view of the same step in ``info["full_obs"]``. Keyword arguments a task does not
use go to its base env, e.g. ``gym.make("guided_rl/Hopper-POMDP-v0", version="v4")``.

Heavy modules (Box2D, MuJoCo) are imported only when a task is made: registration uses
string entry points.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from guided_rl.suggest import did_you_mean

__all__ = ["TASK_IDS", "make_task", "register_envs"]

_MUJOCO_TASKS = (
    "HalfCheetah",
    "Hopper",
    "InvertedDoublePendulum",
    "Reacher",
    "Swimmer",
    "Walker2d",
)

TASK_IDS: tuple[str, ...] = (
    "guided_rl/RockSample-4-4-v0",
    "guided_rl/RockSample-5-7-v0",
    "guided_rl/RockSample-v0",
    "guided_rl/LunarLander-POMDP-v0",
    "guided_rl/Noisy-LunarLander-v0",
    *(f"guided_rl/{task}-POMDP-v0" for task in _MUJOCO_TASKS),
)

# Base time limits of the MuJoCo tasks (the same in v4 and v5; checked in the tests against
# gymnasium's registry). Hard-coded so that registering does not need the MuJoCo specs.
_MUJOCO_MAX_STEPS = {task: 50 if task == "Reacher" else 1000 for task in _MUJOCO_TASKS}


def _registrations() -> dict[str, dict[str, Any]]:
    regs: dict[str, dict[str, Any]] = {
        "guided_rl/RockSample-4-4-v0": {
            "entry_point": "guided_rl.envs.rocksample:RockSampleEnv",
            "max_episode_steps": 100,
            "kwargs": {"n": 4, "k": 4},
        },
        "guided_rl/RockSample-5-7-v0": {
            "entry_point": "guided_rl.envs.rocksample:RockSampleEnv",
            "max_episode_steps": 100,
            "kwargs": {"n": 5, "k": 7},
        },
        "guided_rl/RockSample-v0": {
            "entry_point": "guided_rl.envs.rocksample:RockSampleEnv",
            "max_episode_steps": 100,
        },
        "guided_rl/LunarLander-POMDP-v0": {
            "entry_point": "guided_rl.envs.lunar_lander:LunarLanderPOMDP",
            "max_episode_steps": 1000,
        },
        "guided_rl/Noisy-LunarLander-v0": {
            "entry_point": "guided_rl.envs.lunar_lander:NoisyLunarLander",
            "max_episode_steps": 1000,
        },
    }
    for task in _MUJOCO_TASKS:
        regs[f"guided_rl/{task}-POMDP-v0"] = {
            "entry_point": "guided_rl.envs.mujoco:make_mujoco_task",
            "max_episode_steps": _MUJOCO_MAX_STEPS[task],
            "kwargs": {"task": task},
        }
    return regs


def register_envs() -> None:
    """Register every guided_rl task with Gymnasium (idempotent: registered ids are skipped)."""
    for env_id, reg in _registrations().items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **reg)


def make_task(task_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make(task_id, **kwargs)`` with a clear error for an unknown id.

    Any registered Gymnasium id works; ``guided_rl/`` ids are registered on first use.

    Raises:
        ValueError: ``unknown task 'X'; known tasks: ...`` (with a close match when one exists).
    """
    register_envs()
    if task_id not in gym.registry:
        # also try ids typed without the namespace
        hint = did_you_mean(task_id, TASK_IDS, f"guided_rl/{task_id}")
        raise ValueError(f"unknown task '{task_id}'{hint}; known tasks: {', '.join(TASK_IDS)}")
    return gym.make(task_id, **kwargs)
