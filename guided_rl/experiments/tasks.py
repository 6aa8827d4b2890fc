"""What the experiments need to know about a task: its defaults (read from the registry,
:mod:`guided_rl.envs.registry`), its id and options checked with errors that name them."""

from __future__ import annotations

import importlib
import inspect
import re
from typing import Any

import gymnasium as gym

import guided_rl  # noqa: F401  (registers the tasks)
from guided_rl.envs.registry import GENERIC_DEFAULTS, TASKS, TaskDefaults
from guided_rl.suggest import did_you_mean


def task_defaults(task: str) -> TaskDefaults:
    """Defaults for ``task`` (:mod:`guided_rl.envs.registry`); a task that is not in the
    registry gets :data:`~guided_rl.envs.registry.GENERIC_DEFAULTS` (batch 2048, 5 frames)."""
    return TASKS[task].defaults if task in TASKS else GENERIC_DEFAULTS


def registered(task: str) -> bool:
    """Whether ``task`` is in the library's registry (else its defaults are the generic ones)."""
    return task in TASKS


def check_task_id(task: str) -> None:
    """Raise ``ValueError`` naming ``task`` if Gymnasium does not know it. ``module:Env-v0``
    (Gymnasium's convention) imports ``module`` first, which registers the user's env."""
    if isinstance(task, str) and ":" in task:
        _check_module_task(task)
        return
    if not isinstance(task, str) or task not in gym.registry:
        known = [t for t in gym.registry if t.startswith("guided_rl/")]
        # A grl short name ("Hopper-POMDP", as presets and sweeps accept) means our task.
        ours = f"guided_rl/{task}-v0"
        hint = f" (did you mean {ours!r}?)" if ours in gym.registry else ""
        hint = hint or did_you_mean(task, gym.registry)
        raise ValueError(
            f"unknown task {task!r}{hint}; guided_rl tasks: {', '.join(sorted(known))} "
            "(a task of your own: --task your.module:YourEnv-v0)"
        )


def _check_module_task(task: str) -> None:
    module, _, env_id = task.partition(":")
    if not module or not env_id:
        raise ValueError(f"task {task!r}: expected module:EnvId, e.g. my_pkg.envs:MyEnv-v0")
    try:
        importlib.import_module(module)
    except ImportError as err:
        raise ValueError(f"task {task!r}: cannot import module {module!r} ({err})") from None
    if env_id not in gym.registry:
        hint = did_you_mean(env_id, gym.registry)
        raise ValueError(
            f"task {task!r}: module {module!r} was imported but registers no env {env_id!r}{hint}"
        )


def parse_hide(text: str) -> list[int | tuple[int, int]]:
    """``--hide`` syntax: comma-separated dims and inclusive ranges, ``"2-6"``, ``"0,3,5-7"``."""
    items: list[int | tuple[int, int]] = []
    for part in str(text).split(","):
        part = part.strip()
        start, dash, stop = part.partition("-")
        try:
            items.append((int(start), int(stop)) if dash else int(start))
        except ValueError:
            raise ValueError(
                f"--hide {text!r}: {part!r} is not a dim or an inclusive range like 2-6"
            ) from None
    return items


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


def make_task(
    task: str,
    options: dict[str, Any],
    hide: str | None = None,
    noise: float | None = None,
    state: bool = False,
) -> gym.Env:
    """``gym.make(task, **options)``, where an option the task does not have is a
    ``ValueError`` naming it (Gymnasium raises a ``TypeError`` from inside the constructor).

    ``hide`` (``--hide 2-6``) or ``noise`` (``--noise 0.05``) turn a fully observable env into a
    task on the spot: the partial view hides those dims (zeros) or adds N(0, noise²), and
    ``info["full_obs"]`` holds the env's own observation. ``state`` (``--state``) makes a task of
    an env with a privileged state of another form (POPGym's ``get_state()``): partial view
    ``[obs, zeros]``, full view ``[obs, state]`` (:class:`guided_rl.wrappers.state.PrivilegedState`)."""
    check_task_id(task)
    try:
        env = gym.make(task, **options)
    except TypeError as err:
        match = _UNEXPECTED.search(str(err))
        if match is None or match.group(1) not in options:
            raise
        key, listed = match.group(1), _listed_options(task)
        hint = did_you_mean(key, listed)
        raise ValueError(
            f"task {task} has no option {key!r}{hint}; options it names: {', '.join(listed)}"
        ) from None
    if state:
        from guided_rl.wrappers.state import PrivilegedState

        try:
            return PrivilegedState(env)
        except ValueError as err:
            env.close()
            raise ValueError(f"--state on {task}: {err}") from None
    if hide is None and noise is None:
        return env
    from guided_rl.experiments.checkpoint import wrapper_layers
    from guided_rl.wrappers.partial import MaskedObservation, NoisyObservation, PartialObservation

    if any(
        isinstance(layer, PartialObservation) for layer in wrapper_layers(env)
    ) or task.startswith("guided_rl/"):
        env.close()
        raise ValueError(
            f"--hide/--noise make a task of a fully observable env; {task} already has a "
            "partial view (use its own options, see `grl tasks`)"
        )
    try:
        if hide is not None:
            return MaskedObservation(env, parse_hide(hide))
        return NoisyObservation(env, sigma=noise)
    except ValueError as err:
        env.close()
        flag = f"--hide {hide}" if hide is not None else f"--noise {noise}"
        raise ValueError(f"{flag} on {task}: {err}") from None
