"""Every task of the library in one registry (docs/methods.md, "Adding a task").

A :class:`Task` is what the library knows about one Gymnasium id: how to build it (entry
point, time limit, keywords), the thesis's defaults for experiments on it (the on-policy batch,
the history, the reported metric) and its name in reports. Gymnasium registration
(:func:`guided_rl.envs.register_envs`), ``grl train``'s defaults, the presets and
``grl report`` all read :data:`TASKS`; adding a task is one entry here and its tests.

A Gymnasium id that is not here (a user's own env) gets :data:`GENERIC_DEFAULTS`, and the run
records that it did (``config.json``, ``_meta.task_defaults``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

MUJOCO_TASKS: tuple[str, ...] = (
    "HalfCheetah",
    "Hopper",
    "InvertedDoublePendulum",
    "Reacher",
    "Swimmer",
    "Walker2d",
)
"""The masked MuJoCo tasks (thesis table 4.2), whose ``-POMDP`` suffix reports drop."""


@dataclass(frozen=True)
class TaskDefaults:
    """Per-task defaults of the thesis's experiments (section 4.2, appendix A)."""

    on_policy_batch: int
    """Timesteps per batch of COPOS/TRPO (table A.1/A.4)."""
    history_length: int = 5
    include_flag: bool = True
    include_prev_action: bool = True
    metric: str = "return"
    """What the thesis reports: ``return`` or ``discounted_return`` (RockSample)."""


GENERIC_DEFAULTS = TaskDefaults(2048)
"""Defaults of a task that is not in the registry: SB3's batch of 2048, 5 frames."""


@dataclass(frozen=True)
class Task:
    """One task: how Gymnasium builds it, the experiments' defaults, its name in reports."""

    id: str
    entry_point: str
    max_episode_steps: int
    defaults: TaskDefaults
    report_name: str
    """The name reports and the thesis's tables use: ``RockSample(4,4)``, ``Hopper``."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keywords of the entry point (``gym.make`` options override them)."""
    references: Callable[[dict[str, Any]], dict[str, float]] | None = None
    """Reference values of the reported metric that reports set our cells against (label ->
    value), computed when asked for the runs' ``env_kwargs`` (a value that depends on an option,
    RockSample's layout, follows it); ``None``: none known."""
    trap: str | None = None
    """The label of a reference value that is a policy runs settle at and rarely leave
    (RockSample's exit policy): reports count the seeds of each cell that ended above it and
    test that count against the thesis's cell (:func:`guided_rl.analysis.stats.two_point_reading`);
    ``None``: no such policy."""

    def registration(self) -> dict[str, Any]:
        """Keywords of ``gymnasium.register`` for this task."""
        reg: dict[str, Any] = {
            "entry_point": self.entry_point,
            "max_episode_steps": self.max_episode_steps,
        }
        if self.kwargs:
            reg["kwargs"] = dict(self.kwargs)
        return reg


_ROCKSAMPLE = TaskDefaults(5000, metric="discounted_return")

# The best POMDP solutions of the classic RockSample(4,4) (HSVI, SARSOP) score about 18 in the
# planning literature, with the same layout and sensor (issue 11).
_ROCKSAMPLE_POMDP_LITERATURE = {(4, 4): 18.0}


# The policy that ends most RockSample runs: walk East off the grid at once, never sampling.
ROCKSAMPLE_EXIT = "leaving East at once"

# The options that move RockSample's reference values: another layout has another optimum, and
# the literature's POMDP value is known for the classic layout only.
_ROCKSAMPLE_LAYOUT_OPTIONS = ("rock_positions", "start", "distance", "layout_seed")


def _rocksample_references(n: int, k: int) -> Callable[[dict[str, Any]], dict[str, float]]:
    def references(options: dict[str, Any]) -> dict[str, float]:
        from guided_rl.envs.rocksample import RockSampleEnv

        layout = {key: options[key] for key in _ROCKSAMPLE_LAYOUT_OPTIONS if key in options}
        env = RockSampleEnv(n=n, k=k, **layout)
        values = {ROCKSAMPLE_EXIT: env.exit_value()}
        pomdp = _ROCKSAMPLE_POMDP_LITERATURE.get((n, k))
        if pomdp is not None and not layout:
            values["best POMDP solutions (literature, about)"] = pomdp
        values["full-information optimum (exact)"] = env.full_information_value()
        return values

    return references


_LUNAR = TaskDefaults(5000)
_MUJOCO = TaskDefaults(2000)

TASKS: dict[str, Task] = {
    t.id: t
    for t in (
        Task(
            "guided_rl/RockSample-4-4-v0",
            "guided_rl.envs.rocksample:RockSampleEnv",
            100,
            _ROCKSAMPLE,
            "RockSample(4,4)",
            {"n": 4, "k": 4},
            _rocksample_references(4, 4),
            trap=ROCKSAMPLE_EXIT,
        ),
        Task(
            "guided_rl/RockSample-5-7-v0",
            "guided_rl.envs.rocksample:RockSampleEnv",
            100,
            _ROCKSAMPLE,
            "RockSample(5,7)",
            {"n": 5, "k": 7},
            _rocksample_references(5, 7),
            trap=ROCKSAMPLE_EXIT,
        ),
        Task(
            "guided_rl/RockSample-v0",
            "guided_rl.envs.rocksample:RockSampleEnv",
            100,
            _ROCKSAMPLE,
            "RockSample",
        ),
        Task(
            "guided_rl/LunarLander-POMDP-v0",
            "guided_rl.envs.lunar_lander:LunarLanderPOMDP",
            1000,
            _LUNAR,
            "LunarLander-POMDP",
        ),
        Task(
            "guided_rl/Noisy-LunarLander-v0",
            "guided_rl.envs.lunar_lander:NoisyLunarLander",
            1000,
            # The thesis feeds Noisy-LunarLander a single view, no flag, no previous action
            # (section 4.1.1).
            TaskDefaults(5000, history_length=1, include_flag=False, include_prev_action=False),
            "Noisy-LunarLander",
        ),
        # Time limits are the base envs' (1000 steps, Reacher 50; the same in v4 and v5, checked
        # in the tests against Gymnasium's registry), written here so that registering does not
        # need the MuJoCo specs.
        *(
            Task(
                f"guided_rl/{name}-POMDP-v0",
                "guided_rl.envs.mujoco:make_mujoco_task",
                50 if name == "Reacher" else 1000,
                _MUJOCO,
                name,
                {"task": name},
            )
            for name in MUJOCO_TASKS
        ),
    )
}

TASK_IDS: tuple[str, ...] = tuple(TASKS)
"""The ids of every task of the library."""
