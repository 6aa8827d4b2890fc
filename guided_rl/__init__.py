"""guided_rl: guided reinforcement learning under partial observability.

Importing the package registers the thesis's tasks with Gymnasium under the ``guided_rl/``
namespace. Heavy pieces (algorithms, torch) load lazily on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from guided_rl.envs import TASK_IDS, register_envs

__version__ = "0.1.0"

register_envs()

# Public names that live in submodules importing torch / SB3; resolved on first access.
_LAZY = {
    "COPOS": "guided_rl.algos.copos",
    "HistoryObservation": "guided_rl.wrappers.history",
    "MaskedObservation": "guided_rl.wrappers.partial",
    "FunctionObservation": "guided_rl.wrappers.partial",
    "NoisyObservation": "guided_rl.wrappers.partial",
    "GuidanceCallback": "guided_rl.guidance.callback",
    "GuidedReplayBuffer": "guided_rl.guidance.buffer",
    "LinearSchedule": "guided_rl.guidance.schedules",
    "ExponentialSchedule": "guided_rl.guidance.schedules",
    "CosineSchedule": "guided_rl.guidance.schedules",
    "load": "guided_rl.experiments.loading",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'guided_rl' has no attribute {name!r}")


__all__ = ["TASK_IDS", "register_envs", "__version__", *_LAZY]
