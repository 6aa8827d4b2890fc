"""Guidance: schedules for p_full, the mixing callback and the guided replay buffer."""

from guided_rl.guidance.schedules import (
    SCHEDULES,
    ConstantSchedule,
    CosineSchedule,
    ExponentialSchedule,
    LinearSchedule,
    Schedule,
    make_schedule,
)

__all__ = [
    "SCHEDULES",
    "ConstantSchedule",
    "CosineSchedule",
    "ExponentialSchedule",
    "LinearSchedule",
    "Schedule",
    "make_schedule",
    "GuidanceCallback",
    "GuidedReplayBuffer",
]


def __getattr__(name):
    # The callback and buffer import SB3/torch: load them on first use.
    if name == "GuidanceCallback":
        from guided_rl.guidance.callback import GuidanceCallback

        return GuidanceCallback
    if name == "GuidedReplayBuffer":
        from guided_rl.guidance.buffer import GuidedReplayBuffer

        return GuidedReplayBuffer
    raise AttributeError(name)
