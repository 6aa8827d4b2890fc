"""What the experiments need to know about a task: batch size family and history defaults."""

from __future__ import annotations

import difflib
import inspect
import re
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

import guided_rl  # noqa: F401  (registers the tasks)
from guided_rl.envs.mujoco import MUJOCO_TASKS


@dataclass(frozen=True)
class TaskDefaults:
    """Per-task defaults of the thesis (section 4.2, appendix A)."""

    on_policy_batch: int
    """Timesteps per batch of COPOS/TRPO (table A.1/A.4)."""
    history_length: int = 5
    include_flag: bool = True
    include_prev_action: bool = True
    metric: str = "return"
    """What the thesis reports: ``return`` or ``discounted_return`` (RockSample)."""


_ROCKSAMPLE = TaskDefaults(5000, metric="discounted_return")
_LUNAR = TaskDefaults(5000)
_MUJOCO = TaskDefaults(2000)
_OTHER = TaskDefaults(2048)

TASK_DEFAULTS: dict[str, TaskDefaults] = {
    "guided_rl/RockSample-4-4-v0": _ROCKSAMPLE,
    "guided_rl/RockSample-5-7-v0": _ROCKSAMPLE,
    "guided_rl/RockSample-v0": _ROCKSAMPLE,
    "guided_rl/LunarLander-POMDP-v0": _LUNAR,
    # The thesis feeds Noisy-LunarLander a single view, no flag, no previous action (§4.1.1).
    "guided_rl/Noisy-LunarLander-v0": TaskDefaults(
        5000, history_length=1, include_flag=False, include_prev_action=False
    ),
    **{f"guided_rl/{name}-POMDP-v0": _MUJOCO for name in MUJOCO_TASKS},
}


def task_defaults(task: str) -> TaskDefaults:
    """Defaults for ``task``; user-registered tasks get generic ones (batch 2048, 5 frames)."""
    return TASK_DEFAULTS.get(task, _OTHER)


def check_task_id(task: str) -> None:
    """Raise ``ValueError`` naming ``task`` if Gymnasium does not know it."""
    if not isinstance(task, str) or task not in gym.registry:
        known = [t for t in gym.registry if t.startswith("guided_rl/")]
        # A grl short name ("Hopper-POMDP", as presets and sweeps accept) means our task.
        ours = f"guided_rl/{task}-v0"
        close = [ours] if ours in gym.registry else []
        close = close or difflib.get_close_matches(str(task), list(gym.registry), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(
            f"unknown task {task!r}{hint}; guided_rl tasks: {', '.join(sorted(known))}"
        )


def _listed_options(task: str) -> list[str]:
    """The options of ``task``'s constructor that its signature names (for "did you mean")."""
    from gymnasium.envs.registration import load_env_creator

    from guided_rl.experiments.algorithms import constructor_keywords

    creator = gym.spec(task).entry_point
    creator = load_env_creator(creator) if isinstance(creator, str) else creator
    if inspect.isclass(creator):
        names = constructor_keywords(creator)
    else:
        names = set(inspect.signature(creator).parameters)
    return sorted(n for n in names if n not in ("args", "kwargs", "task"))


_UNEXPECTED = re.compile(r"unexpected keyword argument '(\w+)'")


def make_task(task: str, options: dict[str, Any]) -> gym.Env:
    """``gym.make(task, **options)``, where an option the task does not have is a
    ``ValueError`` naming it (Gymnasium raises a ``TypeError`` from inside the constructor)."""
    check_task_id(task)
    try:
        return gym.make(task, **options)
    except TypeError as err:
        match = _UNEXPECTED.search(str(err))
        if match is None or match.group(1) not in options:
            raise
        key, listed = match.group(1), _listed_options(task)
        close = difflib.get_close_matches(key, listed, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(
            f"task {task} has no option {key!r}{hint}; options it names: {', '.join(listed)}"
        ) from None
