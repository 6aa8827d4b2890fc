"""The thesis's tasks, registered with Gymnasium under the ``guided_rl/`` namespace (the
registry of every task, with its defaults and report name: :mod:`guided_rl.envs.registry`).

Every task returns the **partial view** from ``reset``/``step`` (``gym.make(id)`` is the POMDP)
and the full view of the same step in ``info["full_obs"]``. Keyword arguments a task does not
use go to its base env, e.g. ``gym.make("guided_rl/Hopper-POMDP-v0", version="v4")``.

Heavy modules (Box2D, MuJoCo) are imported only when a task is made: registration uses
string entry points.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from guided_rl.envs.registry import TASK_IDS, TASKS
from guided_rl.suggest import did_you_mean

__all__ = ["TASKS", "TASK_IDS", "make_task", "register_envs"]


def register_envs() -> None:
    """Register every guided_rl task with Gymnasium (idempotent: registered ids are skipped)."""
    for env_id, task in TASKS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **task.registration())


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
