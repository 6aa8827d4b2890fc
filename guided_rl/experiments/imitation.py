"""``grl imitation RUN``: how closely a distill student follows its teacher, split by what the
partial view hides.

A DAgger student (``--regime distill``) imitates a teacher that reads the full history. Where
the partial view shows what the full view shows, the student can in principle copy the teacher;
where it hides something (LunarLander-POMDP's blind band, RockSample's rock qualities, Hopper's
velocities), the teacher's action may depend on what the student cannot see. This measures the
difference on the student's own states: the student plays deterministic episodes of its test
task alone, and at every step its teacher's deterministic action on the full history of the same
state is computed, never executed. Steps are split by whether the newest frame's partial view
equals its full view (``complete``) or not (``hidden``).

For continuous actions the gap is the mean squared difference of the two actions (both clipped
to the action space, as executed) and ``explained = 1 - MSE / Var(teacher's actions)`` in the
group (1: the student's actions are the teacher's; 0: no closer than the teacher's mean action);
for discrete actions it is the share of steps where they differ.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from gymnasium import spaces

from guided_rl.experiments.loading import LoadedRun, check_episodes

#: the two groups of steps, in the order they are reported
GROUPS = ("complete", "hidden")


@dataclass(frozen=True)
class ImitationGroup:
    """The student against its teacher on one group of steps."""

    name: str
    """``complete`` (the newest partial view equals the full view) or ``hidden``."""
    steps: int
    gap: float
    """Mean squared action difference (continuous) or the share of differing actions."""
    explained: float
    """``1 - gap / Var(teacher)`` (continuous); NaN for discrete actions or no spread."""


@dataclass(frozen=True)
class Imitation:
    """Steps of a student's test episodes with the teacher's action beside its own."""

    hidden: np.ndarray
    """Per step: whether the newest partial view differs from the full view."""
    student: np.ndarray
    """The student's executed (deterministic, clipped) actions, one row per step."""
    teacher: np.ndarray
    """The teacher's deterministic (clipped) actions on the same states, never executed."""
    returns: dict[str, list[float]]
    """Each episode's ``return``, ``discounted_return`` (the run's ``report_gamma``) and
    ``length``: the student's alone."""
    discrete: bool
    first_seed: int
    episode: np.ndarray
    """Per step: the episode it belongs to (0 for the one seeded ``first_seed``)."""

    def group(self, name: str) -> ImitationGroup:
        """The gap on the steps of group ``name`` (:data:`GROUPS`)."""
        rows = self.hidden if name == "hidden" else ~self.hidden
        student, teacher = self.student[rows], self.teacher[rows]
        if not len(student):
            return ImitationGroup(name, 0, float("nan"), float("nan"))
        if self.discrete:
            return ImitationGroup(name, len(student), float(np.mean(student != teacher)), np.nan)
        gap = float(np.mean((student - teacher) ** 2))
        spread = float(np.mean(teacher.var(axis=0)))
        explained = 1.0 - gap / spread if spread > 0 else float("nan")
        return ImitationGroup(name, len(student), gap, explained)

    @property
    def groups(self) -> list[ImitationGroup]:
        """Both groups, :data:`GROUPS` order."""
        return [self.group(name) for name in GROUPS]


def teacher_folder(run: LoadedRun) -> Path:
    """A distill run's teacher: ``--teacher`` as given, else the run's own ``teacher/``."""
    from guided_rl.experiments.train import TEACHER_FOLDER

    if run.config.regime != "distill":
        raise ValueError(
            f"{run.path} is a {run.config.regime} run; grl imitation reads distill runs "
            "(a student and its teacher)"
        )
    folder = Path(run.config.teacher) if run.config.teacher else run.path / TEACHER_FOLDER
    if not (folder / "config.json").is_file():
        raise ValueError(f"{run.path}: its teacher {folder} is not a run folder here")
    return folder


def imitation(run: LoadedRun, episodes: int = 10, seed: int | None = None) -> Imitation:
    """Play ``episodes`` deterministic test episodes of the distill student ``run`` (seeded as
    its own evaluations unless ``seed`` is given) and label each step with its teacher's action
    (module docstring). ``run.model`` is pointed at its teacher's folder as
    :func:`teacher_folder` finds it (the training may have named it from another directory)."""
    from guided_rl.experiments.evaluation import (
        episode_results,
        evaluation_seed,
        seed_policy_sampling,
    )
    from guided_rl.experiments.train import make_env

    check_episodes(episodes)
    model = run.model
    model.teacher = str(teacher_folder(run))  # where it is now, whatever the training's cwd
    model._teacher_model = None
    first = evaluation_seed(run.config.seed) if seed is None else seed
    seed_policy_sampling(first)
    # the training rendering: the student's partial history and the full history beside it
    env = make_env(run.config, "partial", training=True)
    newest_view = env.get_wrapper_attr("newest_view")
    discrete = isinstance(env.action_space, spaces.Discrete)
    hidden, student, teacher = [], [], []

    def label(episode: int, obs: np.ndarray, info: dict, action: np.ndarray) -> None:
        hidden.append(
            not np.array_equal(newest_view(info["partial_obs"]), newest_view(info["full_obs"]))
        )
        # both come from SB3's predict, which clips a continuous action to the bounds
        labelled = model.teacher_actions(obs[None]).reshape(np.shape(action))
        student.append(np.atleast_1d(action))
        teacher.append(np.atleast_1d(labelled))

    try:
        returns = episode_results(
            model, env, episodes, True, first, run.config.report_gamma, on_step=label
        )
    finally:
        env.close()
    return Imitation(
        np.asarray(hidden),
        np.asarray(student),
        np.asarray(teacher),
        returns,
        discrete,
        first,
        np.repeat(np.arange(episodes), returns["length"]),
    )


def write_steps(result: Imitation, path: str | Path) -> None:
    """One CSV row per step of ``result``: ``episode``, ``seed``, ``step`` (from 0 in its
    episode), ``hidden`` (0/1), then ``student_i`` and ``teacher_i`` per action dimension."""
    import csv

    width = result.student.shape[1]
    header = ["episode", "seed", "step", "hidden"]
    header += [f"student_{i}" for i in range(width)] + [f"teacher_{i}" for i in range(width)]
    with open(path, "w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(header)
        step, previous = 0, None
        for i in range(len(result.episode)):
            episode = int(result.episode[i])
            step = step + 1 if episode == previous else 0
            previous = episode
            out.writerow(
                [episode, result.first_seed + episode, step, int(result.hidden[i])]
                + [f"{v:.7g}" for v in result.student[i]]
                + [f"{v:.7g}" for v in result.teacher[i]]
            )


def imitation_table(result: Imitation) -> list[str]:
    """``result`` as the lines ``grl imitation`` prints."""
    measure = "actions differ" if result.discrete else "MSE, explained"
    lines = [f"  {'steps':<9} {'count':>7} {'share':>6}  {measure}"]
    total = len(result.hidden)
    for group in result.groups:
        if result.discrete:
            value = f"{group.gap:.3f}"
        else:
            value = f"{group.gap:.4f}, {group.explained:.3f}"
        share = group.steps / total if total else float("nan")
        lines.append(f"  {group.name:<9} {group.steps:>7} {share:>6.3f}  {value}")
    return lines
