"""The algorithms ``grl train`` knows, with the thesis's hyperparameters (appendix A) as defaults."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch.nn as nn

from guided_rl.experiments.tasks import TaskDefaults
from guided_rl.suggest import did_you_mean


@dataclass(frozen=True)
class AlgorithmSpec:
    """How to build one algorithm."""

    import_path: str
    """``module:Class``."""
    on_policy: bool
    defaults: Callable[[TaskDefaults, bool], dict[str, Any]]
    """``(task defaults, discrete actions) -> constructor keywords``."""
    styles: dict[str, str] = field(default_factory=dict)
    """``baseline_style`` -> ``module:Class``; the first is the default, ``import_path`` is used
    when empty (docs/baselines.md)."""
    policy: str = "MlpPolicy"
    """The policy alias the algorithm is built with."""
    history_length: int | None = None
    """Frames of history by default (``None``: the task's); a recurrent policy needs one."""
    label: str | None = None
    """The name in reports (``None``: the algorithm's name in capitals, as the thesis spells
    COPOS, PPO, SAC, TRPO)."""

    def class_path(self, style: str | None = None) -> str:
        """The ``module:Class`` of ``style`` (``None``: the default style)."""
        if not self.styles:
            if style is not None:
                raise ValueError(f"baseline_style applies only to {', '.join(styled_algorithms())}")
            return self.import_path
        if style is None:
            return next(iter(self.styles.values()))
        if style not in self.styles:
            raise ValueError(
                f"unknown baseline_style {style!r}; choose one of {', '.join(self.styles)}"
            )
        return self.styles[style]

    def load_class(self, style: str | None = None):
        module, name = self.class_path(style).split(":")
        return getattr(__import__(module, fromlist=[name]), name)

    def batch(self, task: TaskDefaults, discrete: bool = False) -> int:
        """Steps per iteration by default: the algorithm's ``n_steps`` (PPO's 2048), else the
        task's on-policy batch (COPOS and TRPO, appendix A)."""
        return int(self.defaults(task, discrete).get("n_steps", task.on_policy_batch))


def _ppo(task: TaskDefaults, discrete: bool) -> dict[str, Any]:
    # Table A.2: 2048 steps, 32 minibatches, clip 0.2, GAE 0.99/0.95, 10 epochs, lr 3e-4; 64x64 tanh.
    return dict(
        n_steps=2048,
        batch_size=2048 // 32,
        clip_range=0.2,
        gamma=0.99,
        gae_lambda=0.95,
        n_epochs=10,
        learning_rate=3e-4,
        policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh),
    )


def _recurrent_ppo(task: TaskDefaults, discrete: bool) -> dict[str, Any]:
    # PPO's table A.2 with sb3-contrib's LSTM (one layer of 64, separate actor and critic
    # LSTMs): memory learned instead of a fixed window, the thesis's future work (section 5).
    kwargs = _ppo(task, discrete)
    kwargs["policy_kwargs"] = dict(kwargs["policy_kwargs"], lstm_hidden_size=64)
    return kwargs


def _trust_region(task: TaskDefaults) -> dict[str, Any]:
    """What COPOS (table A.1) and TRPO (table A.4) share: batch, KL bound, CG, GAE, critic."""
    return dict(
        n_steps=task.on_policy_batch,
        target_kl=0.01,
        cg_max_steps=10,
        cg_damping=0.1,
        gamma=0.99,
        gae_lambda=0.98,
        n_critic_updates=5,
        batch_size=64,
        learning_rate=1e-3,
    )


def _trpo(task: TaskDefaults, discrete: bool) -> dict[str, Any]:
    # Table A.4, mapped onto sb3-contrib as in docs/copos_reference.md §8.5; 32x32 tanh.
    return dict(
        **_trust_region(task),
        line_search_shrinking_factor=0.5,
        line_search_max_iter=10,
        policy_kwargs=dict(net_arch=dict(pi=[32, 32], vf=[32, 32]), activation_fn=nn.Tanh),
    )


def _sac(task: TaskDefaults, discrete: bool) -> dict[str, Any]:
    # Table A.3: batch 256, target update every step, 1 gradient step, buffer 5e5, lr 3e-4;
    # 256x256 ReLU.
    return dict(
        batch_size=256,
        target_update_interval=1,
        gradient_steps=1,
        train_freq=1,
        buffer_size=500_000,
        learning_rate=3e-4,
        policy_kwargs=dict(net_arch=[256, 256], activation_fn=nn.ReLU),
    )


def _copos(task: TaskDefaults, discrete: bool) -> dict[str, Any]:
    # Table A.1; networks 2x32 tanh are COPOS's own defaults.
    return dict(**_trust_region(task), entropy_bound=0.01 if discrete else "auto")


ALGORITHMS: dict[str, AlgorithmSpec] = {
    # baseline_style "baselines" (default): as the thesis ran them (OpenAI baselines' ppo2 behind
    # VecNormalize, trpo_mpi); "sb3": the plain libraries.
    "ppo": AlgorithmSpec(
        "stable_baselines3:PPO",
        True,
        _ppo,
        {"baselines": "guided_rl.algos.baselines:BaselinesPPO", "sb3": "stable_baselines3:PPO"},
    ),
    "trpo": AlgorithmSpec(
        "sb3_contrib:TRPO",
        True,
        _trpo,
        {"baselines": "guided_rl.algos.baselines:BaselinesTRPO", "sb3": "sb3_contrib:TRPO"},
    ),
    # baseline_style "fast" (default): SB3's SAC with less overhead, bit-identical results
    # (guided_rl/algos/fast_sac.py); "sb3": SB3's own class.
    "sac": AlgorithmSpec(
        "stable_baselines3:SAC",
        False,
        _sac,
        {"fast": "guided_rl.algos.fast_sac:FastSAC", "sb3": "stable_baselines3:SAC"},
    ),
    # baseline_style "baselines" (default): "fast" behind ppo2's VecNormalize, as the thesis's
    # PPO ran; "fast": the LSTMs run over whole sequences in training, forward passes
    # bit-identical, gradients up to rounding (guided_rl/algos/fast_recurrent.py), raw
    # observations and rewards; "sb3": sb3-contrib's own class.
    "recurrentppo": AlgorithmSpec(
        "sb3_contrib:RecurrentPPO",
        True,
        _recurrent_ppo,
        {
            "baselines": "guided_rl.algos.baselines:BaselinesRecurrentPPO",
            "fast": "guided_rl.algos.fast_recurrent:FastRecurrentPPO",
            "sb3": "sb3_contrib:RecurrentPPO",
        },
        policy="MlpLstmPolicy",
        history_length=1,
        label="RecurrentPPO",
    ),
    "copos": AlgorithmSpec("guided_rl.algos.copos:COPOS", True, _copos),
}


def algorithm_label(algo: str) -> str:
    """``algo`` as reports name it: ``COPOS``, ``TRPO``, ``RecurrentPPO``."""
    spec = ALGORITHMS.get(algo)
    return (spec.label if spec is not None else None) or algo.upper()


#: the pseudo-hyperparameter (``--set baseline_style=sb3``) that picks an algorithm's class
BASELINE_STYLE = "baseline_style"


def styled_algorithms() -> list[str]:
    """The algorithms that have a ``baseline_style``."""
    return [name for name, spec in ALGORITHMS.items() if spec.styles]


def baseline_style(algo: str, overrides: dict[str, Any]) -> str | None:
    """The style a run of ``algo`` with these hyperparameters uses (``None``: no styles)."""
    spec = ALGORITHMS[algo]
    if not spec.styles:
        return None
    return overrides.get(BASELINE_STYLE) or next(iter(spec.styles))


def constructor_keywords(cls) -> set[str]:
    """Every keyword the constructor of ``cls`` (and the bases it forwards to) accepts."""
    names: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters
        names.update(n for n, p in params.items() if p.kind is not p.VAR_KEYWORD and n != "self")
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            break
    return names


_POSITIVE_INTS = (
    "n_steps",
    "batch_size",
    "n_epochs",
    "buffer_size",
    "cg_max_steps",
    "n_critic_updates",
    "line_search_max_iter",
    "gradient_steps",
    "target_update_interval",
    "eta_search_iters",
    "fisher_subsample",
    "n_eta_rounds",
    "dataset_size",
)
_NON_NEGATIVE_INTS = ("learning_starts",)
# name -> (low, high, low included, high included)
_NUMBER_RANGES = {
    "gamma": (0.0, 1.0, False, True),
    "gae_lambda": (0.0, 1.0, True, True),
    "tau": (0.0, 1.0, False, True),
    "learning_rate": (0.0, math.inf, False, False),
    "target_kl": (0.0, math.inf, False, False),
    "cg_damping": (0.0, math.inf, True, False),
    "line_search_shrinking_factor": (0.0, 1.0, False, False),
    "clip_range": (0.0, math.inf, False, False),
    "vf_coef": (0.0, math.inf, True, False),
    "max_grad_norm": (0.0, math.inf, False, False),
    "safe_kl_factor": (0.0, math.inf, False, False),
    "kl_tolerance": (0.0, math.inf, False, False),
    "beta_decay": (0.0, 1.0, True, True),
}


#: constructor keywords grl sets itself: accepted by the class, but a ``--set`` of one would be
#: ignored or clash, so it is an error that says what to use instead
OWNED_BY_GRL = {
    "tensorboard_log": "use --tensorboard (events go to RUN/tensorboard/)",
    "seed": "use --seed",
    "device": "grl trains on the CPU (the config field threads sets torch's threads)",
    "verbose": "the run's logs are its CSV files (and --tensorboard)",
    "env": "use --task",
    "policy": "the policy class follows from --algo",
}


def check_hyperparameters(algo: str, kwargs: dict[str, Any]) -> None:
    """Types and ranges of the hyperparameters grl knows (a ``ValueError`` naming the first bad
    one); callables (schedules) and the algorithms' own string options pass through."""
    for name, value in kwargs.items():
        if name in _POSITIVE_INTS + _NON_NEGATIVE_INTS:
            if value is None and name == "n_eta_rounds":
                continue
            least = 1 if name in _POSITIVE_INTS else 0
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                kind = "a positive integer" if least else "an integer >= 0"
                raise ValueError(f"{algo}: {name} must be {kind}, got {value!r}")
        elif name in _NUMBER_RANGES and not callable(value):
            low, high, low_in, high_in = _NUMBER_RANGES[name]
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            inside = (
                number
                and math.isfinite(value)
                and (value >= low if low_in else value > low)
                and (value <= high if high_in else value < high)
            )
            if not inside:
                interval = f"{'[' if low_in else '('}{low:g}, {high:g}{']' if high_in else ')'}"
                raise ValueError(f"{algo}: {name} must be a number in {interval}, got {value!r}")


def student_kwargs(algo: str, task: TaskDefaults, discrete: bool, overrides: dict[str, Any]):
    """The ``distill`` regime's DAgger class and keywords: a student with the network of
    ``algo``'s actor (its teacher's algorithm), a batch of the algorithm's on-policy size."""
    from guided_rl.algos.distill import DAgger

    overrides = dict(overrides)
    accepted = constructor_keywords(DAgger)
    for key in overrides:
        if key in OWNED_BY_GRL or key == "teacher":
            hint = OWNED_BY_GRL.get(key, "use --teacher RUN")
            raise ValueError(f"distill: {key} is set by grl, not by --set; {hint}")
        if key not in accepted:
            raise ValueError(
                f"distill (DAgger) has no parameter {key!r}{did_you_mean(key, accepted)}"
            )
    spec = ALGORITHMS[algo]
    teacher = spec.defaults(task, discrete)
    net = teacher.get("policy_kwargs", {}).get("net_arch", [32, 32])
    actor = list(net["pi"] if isinstance(net, dict) else net)
    activation = teacher.get("policy_kwargs", {}).get("activation_fn", nn.Tanh)
    kwargs: dict[str, Any] = dict(
        n_steps=spec.batch(task, discrete),
        policy_kwargs=dict(net_arch=dict(pi=actor, vf=[]), activation_fn=activation),
    )
    kwargs.update(overrides)
    check_hyperparameters("distill", kwargs)
    return DAgger, kwargs


def split_for_own_teacher(algo: str, overrides: dict[str, Any]) -> tuple[dict, dict]:
    """``(student's, teacher's)`` part of the ``--set`` of a distill run that trains its own
    teacher: DAgger's parameters go to the student, the teacher algorithm's other parameters
    (COPOS's ``mode``, ``entropy_bound``, ``baseline_style``, ...) to the teacher, the batch
    ``n_steps`` to both. A parameter of neither stays with the student, whose check names it."""
    from guided_rl.algos.distill import DAgger

    student_keys = constructor_keywords(DAgger)
    cls = ALGORITHMS[algo].load_class(overrides.get(BASELINE_STYLE))
    teacher_keys = constructor_keywords(cls) | {BASELINE_STYLE}
    student: dict[str, Any] = {}
    teacher: dict[str, Any] = {}
    for key, value in overrides.items():
        if key in teacher_keys and (key not in student_keys or key == "n_steps"):
            teacher[key] = value
        if key in student_keys or key not in teacher_keys:
            student[key] = value
    return student, teacher


def algorithm_kwargs(algo: str, task: TaskDefaults, discrete: bool, overrides: dict[str, Any]):
    """The algorithm class and its keywords: thesis defaults updated by ``overrides``."""
    spec = ALGORITHMS[algo]
    overrides = dict(overrides)
    style = overrides.pop(BASELINE_STYLE, None)
    try:
        cls = spec.load_class(style)
    except ValueError as err:
        raise ValueError(f"{algo}: {err}") from None
    accepted = constructor_keywords(cls)
    for key in overrides:
        if key in OWNED_BY_GRL:
            raise ValueError(f"{algo}: {key} is set by grl, not by --set; {OWNED_BY_GRL[key]}")
        if key not in accepted:
            hint = did_you_mean(key, sorted(accepted))
            raise ValueError(f"{algo} has no parameter {key!r}{hint}")
    kwargs = spec.defaults(task, discrete)
    kwargs.update(overrides)
    check_hyperparameters(algo, kwargs)
    return cls, kwargs


def table_a4_trpo(env, n_steps: int, seed: int):
    """sb3-contrib's own TRPO with the thesis's table A.4 keywords (``grl train --algo trpo
    --set baseline_style=sb3``) and ``n_steps`` steps an iteration: the baseline that the
    COPOS benchmarks and calibration compare against."""
    # A task's defaults set only the batch of TRPO's keywords.
    task = TaskDefaults(on_policy_batch=n_steps)
    cls, kwargs = algorithm_kwargs("trpo", task, False, {BASELINE_STYLE: "sb3"})
    return cls("MlpPolicy", env, seed=seed, **kwargs)
