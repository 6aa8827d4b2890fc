"""One typed config object per run: every knob of ``grl train``, validated, stored as JSON."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from guided_rl.methods import REGIMES, get_method  # noqa: F401  (REGIMES: re-exported)
from guided_rl.suggest import did_you_mean

REPLAY_MIXINGS = ("step", "sample")
#: how a time-limit cut enters the value targets: SB3 bootstraps it; OpenAI baselines (the
#: thesis's code) treats it as terminal
TRUNCATIONS = ("bootstrap", "terminal")


def _suggest(word: str, choices) -> str:
    return did_you_mean(word, choices)


@dataclass
class TrainConfig:
    """Everything needed to rerun one training run.

    Derived values (iterations, schedule end) are computed from these fields, never stored as
    separate knobs.
    """

    task: str
    """Gymnasium id of the task, e.g. ``guided_rl/RockSample-4-4-v0``."""
    algo: str
    """Algorithm: ``ppo``, ``trpo``, ``sac`` or ``copos``."""
    regime: str = "guided"
    """``full`` (train and test on the full view), ``partial`` or ``guided`` (GRL)."""
    steps: int = 100_000
    """Training budget in environment steps (all vectorized environments together)."""
    seed: int = 0
    """Seed of the algorithm, the environments and the guidance draws."""
    n_envs: int = 1
    """Number of vectorized training environments (the thesis uses 1)."""
    history_length: int | None = None
    """Frames per observation; ``None`` takes the task's default (5; 1 for Noisy-LunarLander)."""
    include_flag: bool | None = None
    """Put the full/partial flag in every frame; ``None``: task default."""
    include_prev_action: bool | None = None
    """Put the previous action in every frame; ``None``: task default."""
    clear_history_on_reset: bool = True
    """Zero the frames at every reset; ``False`` keeps the previous episode's frames behind the
    new episode's first one (the original LunarLander-POMDP code)."""
    schedule: str = "linear"
    """Shape of ``p_full`` for the guided regime: ``linear``, ``exponential`` or ``cosine``."""
    schedule_end: float = 0.5
    """Fraction of training at which ``p_full`` reaches 0 (the thesis: mid-training)."""
    replay_mixing: str = "step"
    """Guided off-policy only: ``step`` (the thesis) or ``sample`` (mix at sampling time)."""
    truncation: str = "bootstrap"
    """A time-limit cut: ``bootstrap`` the value of the last state (SB3) or ``terminal``
    (OpenAI baselines, as the thesis ran)."""
    report_gamma: float = 0.95
    """Discount of the logged ``discounted_return`` (0.95: the thesis's RockSample metric)."""
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    """Overrides of the algorithm's defaults (e.g. ``{"n_steps": 512}``)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Options passed to ``gym.make(task, **env_kwargs)``."""
    hide: str | None = None
    """Make a task of a fully observable env: the partial view hides these dims (``"2-6"``,
    ``"0,3,5-7"``; inclusive ranges), ``info["full_obs"]`` is the env's observation."""
    noise: float | None = None
    """Make a task of a fully observable env: the partial view adds N(0, noise²) to every dim."""
    state: bool = False
    """Make a task of an env with a privileged state of another form (POPGym's
    ``get_state()`` and ``state_space``): partial view ``[obs, zeros]``, full ``[obs, state]``."""
    teacher: str | None = None
    """The ``distill`` regime: the folder of the teacher, a ``full`` run of the same task."""
    teacher_steps: int | None = None
    """The ``distill`` regime without ``teacher``: train the teacher first, a ``full`` run of
    this config for this many steps, into ``RUN/teacher``. As with ``teacher``, the student
    trains ``steps`` and the reported budget is ``steps`` plus the teacher's steps."""
    progress_interval: int = 5000
    """Off-policy: environment steps between two rows of progress.csv."""
    checkpoint_interval: int = 50_000
    """Environment steps between two checkpoints (taken at iteration boundaries)."""
    eval_interval: int = 100_000
    """Environment steps between two evaluations on the test view (``eval.csv``)."""
    eval_episodes: int = 5
    """Episodes per evaluation, for the deterministic and for the stochastic policy each."""
    threads: int = 1
    """torch threads (1: one core per run, and reproducible)."""
    progress_bar: bool = False
    """Show a progress bar while training."""
    tensorboard: bool = False
    """Also write SB3's and grl's scalars as TensorBoard events into ``RUN/tensorboard/``."""

    def __post_init__(self) -> None:
        self.validate()

    @property
    def steps_with_own_teacher(self) -> int:
        """Steps this run trains: its own, plus its own teacher's (``teacher_steps``)."""
        return self.steps + (self.teacher_steps or 0)

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad field."""
        from guided_rl.experiments.algorithms import ALGORITHMS
        from guided_rl.experiments.tasks import check_task_id

        check_task_id(self.task)
        if self.algo not in ALGORITHMS:
            raise ValueError(
                f"unknown algorithm {self.algo!r}{_suggest(self.algo, ALGORITHMS)}; "
                f"expected one of {sorted(ALGORITHMS)}"
            )
        method = get_method(self.regime)
        if self.teacher_steps is not None and (
            not isinstance(self.teacher_steps, int)
            or isinstance(self.teacher_steps, bool)
            or self.teacher_steps < 1
        ):
            raise ValueError(
                f"teacher_steps must be a positive integer, got {self.teacher_steps!r}"
            )
        if method.teacher and not (self.teacher or self.teacher_steps):
            raise ValueError(
                f"the {self.regime} regime needs a teacher: --teacher RUN (the folder of a full "
                f"run of {self.task}) or --teacher-steps N (train one first, for N steps)"
            )
        if self.teacher is not None and self.teacher_steps is not None:
            raise ValueError("give --teacher RUN or --teacher-steps N, not both")
        if (
            method.teacher
            and self.algo in ALGORITHMS
            and ALGORITHMS[self.algo].policy != "MlpPolicy"
        ):
            # The student (guided_rl/algos/distill.py) is a feed-forward policy, and a
            # recurrent teacher would need its memory carried through the student's rollouts.
            feedforward = ", ".join(a for a, s in ALGORITHMS.items() if s.policy == "MlpPolicy")
            raise ValueError(
                f"the {self.regime} regime has no {self.algo} student or teacher (a recurrent "
                f"policy); use one of {feedforward}"
            )
        for name in ("teacher", "teacher_steps"):
            if getattr(self, name) is not None and not method.teacher:
                flag = name.replace("_", "-")
                raise ValueError(f"--{flag} applies to the distill regime, not to {self.regime}")
        for name in (
            "steps",
            "n_envs",
            "threads",
            "progress_interval",
            "checkpoint_interval",
            "eval_interval",
            "eval_episodes",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if sum((self.hide is not None, self.noise is not None, bool(self.state))) > 1:
            raise ValueError(
                "give one of --hide, --noise and --state, not several (one partial view per task)"
            )
        if self.hide is not None:
            from guided_rl.experiments.tasks import parse_hide

            parse_hide(self.hide)
        if self.noise is not None and not (
            isinstance(self.noise, (int, float)) and math.isfinite(self.noise) and self.noise > 0
        ):
            raise ValueError(f"--noise must be a positive number, got {self.noise!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.history_length is not None and (
            not isinstance(self.history_length, int) or self.history_length < 1
        ):
            raise ValueError(f"history_length must be an integer >= 1, got {self.history_length!r}")
        from guided_rl.guidance.schedules import SCHEDULES

        if self.schedule not in SCHEDULES or self.schedule == "constant":
            shapes = sorted(set(SCHEDULES) - {"constant"})
            raise ValueError(
                f"unknown schedule {self.schedule!r}{_suggest(self.schedule, shapes)}; "
                f"expected one of {shapes}"
            )
        if not (
            isinstance(self.schedule_end, (int, float))
            and not isinstance(self.schedule_end, bool)
            and math.isfinite(self.schedule_end)
            and self.schedule_end > 0
        ):
            raise ValueError(
                "schedule_end is where p_full reaches 0, as a positive fraction of training "
                f"(above 1 it never does), got {self.schedule_end!r}"
            )
        if self.replay_mixing not in REPLAY_MIXINGS:
            raise ValueError(
                f"unknown replay_mixing {self.replay_mixing!r}; expected one of {REPLAY_MIXINGS}"
            )
        if self.truncation not in TRUNCATIONS:
            raise ValueError(
                f"unknown truncation {self.truncation!r}{_suggest(self.truncation, TRUNCATIONS)}; "
                f"expected one of {TRUNCATIONS}"
            )
        if not 0 <= self.report_gamma <= 1:
            raise ValueError(f"report_gamma must lie in [0, 1], got {self.report_gamma}")
        if not isinstance(self.clear_history_on_reset, bool):
            raise ValueError(
                f"clear_history_on_reset must be true or false, got {self.clear_history_on_reset!r}"
            )
        for name in ("algo_kwargs", "env_kwargs"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a mapping, got {getattr(self, name)!r}")

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    # Fields that change how a run is shown or checkpointed, not what it computes.
    PRESENTATION = ("progress_bar", "tensorboard")

    def differences(self, other: TrainConfig) -> list[str]:
        """Names of the fields (other than presentation ones) where ``other`` differs."""
        mine, theirs = self.to_dict(), other.to_dict()
        return [k for k in mine if k not in self.PRESENTATION and mine[k] != theirs[k]]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from a mapping; an unknown key is an error naming it (config typos)."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in data if k not in names]
        if unknown:
            key = unknown[0]
            raise ValueError(f"unknown config key {key!r}{_suggest(key, names)}")
        missing = [n for n in ("task", "algo") if n not in data]
        if missing:
            raise ValueError(f"config lacks required key {missing[0]!r}")
        return cls(**data)

    @classmethod
    def load(cls, path: str | Path) -> TrainConfig:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"config file {path} does not exist") from None
        except json.JSONDecodeError as err:
            raise ValueError(f"config file {path} is not valid JSON: {err}") from None
        data.pop("_meta", None)
        return cls.from_dict(data)

    # ------------------------------------------------------------------ derived values
    def total_iterations(self, n_steps: int) -> int:
        """On-policy iterations SB3 will run: it stops once ``num_timesteps >= steps``."""
        return math.ceil(self.steps / (n_steps * self.n_envs))
