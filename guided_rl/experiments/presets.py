"""Every experiment of the thesis's chapter 4 as a preset (budgets and seeds of section 4.2).

A preset expands into runs: task x (algorithm, regime) x seed. The thesis's published values
live in ``guided_rl/data/thesis_results.csv``; ``grl report`` prints them next to ours.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from guided_rl.envs.mujoco import MUJOCO_TASKS as MUJOCO
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.tasks import task_defaults
from guided_rl.methods import BASELINE_METHOD, get_method
from guided_rl.suggest import did_you_mean

# Reproductions run COPOS in safe mode: faithful mode reproduces the original's irreversible
# collapse once a discrete policy has converged (eta at its floor, an exploding final step;
# see docs/copos.md), so a faithful run's final return measures how long it ran after
# convergence. Pass --set mode=faithful to a sweep for the original behaviour.
COPOS_REPRODUCTION = {"mode": "safe"}

# COPOS and TRPO collect the thesis's batch (5000 or 2000 steps) with 5 environments of
# batch/5 steps each: the same batch and iterations, about twice the rate of one environment
# (docs/experiments.md). --n-envs 1 --set n_steps=BATCH is the thesis's single environment.
# RecurrentPPO (beyond the thesis) collects PPO's 2048 with 8 environments of 256 steps: its
# LSTM steps all of them in one call, about twice the rate of one (docs/speed.md).
BATCH_ENVS = {"copos": 5, "trpo": 5, "recurrentppo": 8}


def algorithm_batch(algo: str, task: str) -> int:
    """Steps per iteration of ``algo`` on ``task`` by default: the task's on-policy batch for
    COPOS and TRPO (appendix A), PPO's 2048 for PPO and RecurrentPPO."""
    from guided_rl.experiments.algorithms import ALGORITHMS

    return ALGORITHMS[algo].batch(task_defaults(task))


@dataclass(frozen=True)
class Cell:
    """One column of a thesis table: an algorithm trained in one regime."""

    algo: str
    regime: str
    seeds: int = 50
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    """Hyperparameters of this cell beyond the defaults (COPOS: ``mode="safe"``)."""
    n_envs: int = 1
    """Environments that collect the task's on-policy batch together (``n_steps = batch/n_envs``)."""

    def run_fields(self, task: str, n_envs: int | None = None) -> dict[str, Any]:
        """The cell's ``n_envs`` (``n_envs`` given: that one) and hyperparameters on ``task``;
        a cell that splits its batch gets ``n_steps = batch / n_envs``."""
        n = self.n_envs if n_envs is None else n_envs
        kwargs = dict(self.algo_kwargs)
        if self.n_envs > 1 and n > 1:
            batch = algorithm_batch(self.algo, task)
            if batch % n:
                raise ValueError(f"--n-envs {n} does not divide the batch {batch} of {task}")
            kwargs["n_steps"] = batch // n
        return {"n_envs": n, "algo_kwargs": kwargs}


@dataclass(frozen=True)
class Preset:
    """One experiment: tasks with their budgets, the cells, task options."""

    name: str
    description: str
    budgets: dict[str, int]
    """Task id -> training steps (section 4.2)."""
    cells: tuple[Cell, ...]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Task options of every run."""
    task_env_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Task id -> options of that task's runs only (after ``env_kwargs``)."""
    teacher_share: float | None = None
    """The distill cells' default ``--teacher-share`` (``None``: they need ``--teacher``)."""

    def runs(
        self,
        seeds: int | None = None,
        steps_scale: float = 1.0,
        seed_start: int = 0,
        tasks: list[str] | None = None,
        algos: list[str] | None = None,
        regimes: list[str] | None = None,
        teacher: str | None = None,
        teacher_share: float | None = None,
        **overrides: Any,
    ) -> list[TrainConfig]:
        """The preset's run configs; ``seeds`` replaces every cell's seed count. ``teacher`` is
        the teacher folder of the runs of a teacher's method (``distill``), a template with
        ``{seed}``, ``{task}`` and ``{algo}`` (:func:`teacher_folder`); ``teacher_share``
        instead has each of them train its own teacher first (:func:`distill_budget`)."""
        if not (math.isfinite(steps_scale) and steps_scale > 0):
            raise ValueError(f"--steps-scale must be a positive number, got {steps_scale}")
        if teacher is None and teacher_share is None:
            teacher_share = self.teacher_share
        configs = []
        cells = self.cells_with(regimes or [])
        for task, budget in self.budgets.items():
            if tasks and task not in tasks and short_name(task) not in tasks:
                continue
            for cell in cells:
                if (algos and cell.algo not in algos) or (regimes and cell.regime not in regimes):
                    continue
                cell_fields = cell.run_fields(task, overrides.get("n_envs"))
                for seed in range(
                    seed_start, seed_start + (cell.seeds if seeds is None else seeds)
                ):
                    configs.append(
                        TrainConfig(
                            task=task,
                            algo=cell.algo,
                            regime=cell.regime,
                            seed=seed,
                            teacher=teacher_folder(teacher, cell.regime, task, cell.algo, seed),
                            **distill_budget(
                                cell.regime,
                                max(1, int(round(budget * steps_scale))),
                                teacher_share,
                            ),
                            **{
                                "n_envs": cell_fields["n_envs"],
                                **overrides,
                                # --env-set values win over the preset's task options.
                                "env_kwargs": {
                                    **self.env_kwargs,
                                    **self.task_env_kwargs.get(task, {}),
                                    **overrides.get("env_kwargs", {}),
                                },
                                # --set values win over the cell's own hyperparameters.
                                "algo_kwargs": {
                                    **_cell_parameters(cell, cell_fields, teacher),
                                    **overrides.get("algo_kwargs", {}),
                                },
                            },
                        )
                    )
        if not configs:
            raise ValueError(f"the filters select no run of preset {self.name!r}")
        return configs

    def cells_with(self, regimes: list[str]) -> tuple[Cell, ...]:
        """The preset's cells, plus one per partial cell for every method in ``regimes`` the
        preset has no cell of (``--regime asymmetric``): a method beyond the thesis runs on the
        thesis's tasks, budgets and hyperparameters, next to the partial baseline."""
        for regime in regimes:
            get_method(regime)
        present = {cell.regime for cell in self.cells}
        extra = [
            dataclasses.replace(cell, regime=regime)
            for regime in dict.fromkeys(regimes)
            if regime not in present
            for cell in self.cells
            if cell.regime == BASELINE_METHOD
        ]
        return (*self.cells, *extra)


def _cell_parameters(cell: Cell, cell_fields: dict[str, Any], teacher: str | None) -> dict:
    """The cell's hyperparameters for one of its runs. A student taught by a trained teacher
    (``--teacher``) takes only the part that is not the algorithm's alone: the cell's COPOS
    ``mode`` says how a teacher trains, and this one has (a student that trains its own
    teacher keeps them all and hands the teacher its part)."""
    kwargs = cell_fields["algo_kwargs"]
    if teacher is None or not get_method(cell.regime).teacher:
        return kwargs
    from guided_rl.experiments.algorithms import split_for_own_teacher

    return split_for_own_teacher(cell.algo, kwargs)[0]


def distill_budget(regime: str, budget: int, teacher_share: float | None) -> dict[str, int]:
    """``steps`` (and ``teacher_steps``) of one run of ``budget`` steps: a teacher's method
    (``distill``) with ``teacher_share`` spends that share training its own teacher first and
    the rest on the student, so that every cell of a comparison has the same budget."""
    if teacher_share is None or not get_method(regime).teacher:
        return {"steps": budget}
    if not (isinstance(teacher_share, float) and 0.0 < teacher_share < 1.0):
        raise ValueError(f"--teacher-share must lie strictly between 0 and 1, got {teacher_share}")
    taught = max(1, int(round(budget * teacher_share)))
    if taught >= budget:
        raise ValueError(
            f"--teacher-share {teacher_share} leaves no steps of {budget} to the student"
        )
    return {"steps": budget - taught, "teacher_steps": taught}


def teacher_folder(
    template: str | None, regime: str, task: str, algo: str, seed: int
) -> str | None:
    """The teacher of one run: ``template`` with ``{seed}``, ``{task}`` (short name) and
    ``{algo}`` filled in, for a teacher's method only (``None`` for the others), e.g.
    ``runs/t46/{task}/{algo}-full/seed{seed}``: each student seed learns from its own teacher."""
    if template is None or not get_method(regime).teacher:
        return None
    try:
        return template.format(seed=seed, task=short_name(task), algo=algo)
    except (KeyError, IndexError, ValueError) as err:
        raise ValueError(
            f"--teacher {template!r}: only {{seed}}, {{task}} and {{algo}} can be filled in ({err})"
        ) from None


def short_name(task: str) -> str:
    """``guided_rl/RockSample-4-4-v0`` -> ``RockSample-4-4`` (folder names)."""
    name = task.split("/", 1)[-1]
    return name[:-3] if name.endswith("-v0") else name


#: issue 11's comparison: the ways of using the full state while training, with COPOS
COMPARED_METHODS = (
    "partial", "guided", "asymmetric", "guided-asymmetric", "asymmetric-unbiased", "distill",
)  # fmt: skip


def _cell(algo: str, regime: str, seeds: int = 50) -> Cell:
    """One cell with the presets' settings for ``algo``: COPOS in safe mode, the batch split
    over :data:`BATCH_ENVS` environments."""
    kwargs = dict(COPOS_REPRODUCTION) if algo == "copos" else {}
    return Cell(algo, regime, seeds, kwargs, BATCH_ENVS.get(algo, 1))


def _cells(
    full: tuple[str, ...],
    partial: tuple[str, ...],
    guided: tuple[str, ...],
    seeds: dict[str, int] | None = None,
) -> tuple[Cell, ...]:
    seeds = seeds or {}
    return tuple(
        _cell(algo, regime, seeds.get(algo, 50))
        for regime, algos in (("full", full), ("partial", partial), ("guided", guided))
        for algo in algos
    )


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "table4.4",
            "LunarLander-POMDP, full and partial: COPOS, COPOS-guided, PPO, SAC (20 seeds), TRPO; 5M steps",
            {"guided_rl/LunarLander-POMDP-v0": 5_000_000},
            _cells(
                ("copos", "ppo", "sac", "trpo"),
                ("copos", "ppo", "sac", "trpo"),
                ("copos",),
                seeds={"sac": 20},
            ),
        ),
        Preset(
            "table4.5",
            "Six MuJoCo tasks (v4: the thesis's v2 layouts), full and partial: COPOS, COPOS-guided, "
            "PPO, SAC, SAC-guided, TRPO; 1M steps",
            {f"guided_rl/{t}-POMDP-v0": 1_000_000 for t in MUJOCO},
            _cells(
                ("copos", "ppo", "sac", "trpo"), ("copos", "ppo", "sac", "trpo"), ("copos", "sac")
            ),
            env_kwargs={"version": "v4"},
        ),
        Preset(
            "table4.6",
            "RockSample(4,4) (3M steps) and (5,7) (10M steps), full and partial: COPOS, "
            "COPOS-guided, TRPO",
            {"guided_rl/RockSample-4-4-v0": 3_000_000, "guided_rl/RockSample-5-7-v0": 10_000_000},
            _cells(("copos", "trpo"), ("copos", "trpo"), ("copos",)),
        ),
        Preset(
            "methods",
            "Beyond the thesis (docs/methods.md): COPOS partial, guided, asymmetric, "
            "guided-asymmetric, asymmetric-unbiased, distill (its teacher trained first, half "
            "the budget) and RecurrentPPO partial, guided on RockSample(4,4) (3M steps), "
            "Hopper-POMDP (v4, 1M) and LunarLander-POMDP (5M); 5 seeds",
            {
                "guided_rl/RockSample-4-4-v0": 3_000_000,
                "guided_rl/Hopper-POMDP-v0": 1_000_000,
                "guided_rl/LunarLander-POMDP-v0": 5_000_000,
            },
            tuple(_cell("copos", regime, 5) for regime in COMPARED_METHODS)
            + tuple(_cell("recurrentppo", regime, 5) for regime in ("partial", "guided")),
            # the MuJoCo layout of table 4.5, so that the partial cells are its cells
            task_env_kwargs={"guided_rl/Hopper-POMDP-v0": {"version": "v4"}},
            teacher_share=0.5,
        ),
        Preset(
            "noisy",
            "Noisy-LunarLander (sigma 0.05, one view, no flag): COPOS against COPOS-guided; 5M steps",
            {"guided_rl/Noisy-LunarLander-v0": 5_000_000},
            _cells((), ("copos",), ("copos",)),
        ),
    )
}


def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        hint = did_you_mean(name, PRESETS)
        raise ValueError(f"unknown preset {name!r}{hint}; presets: {', '.join(PRESETS)}")
    return PRESETS[name]
