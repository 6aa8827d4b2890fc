"""Checkpoints that let a killed run resume as if it had never stopped.

A checkpoint holds the model (parameters, optimizers, counters, the pending observation), the
replay buffer where there is one, the RNG states of torch, numpy and Python, the state of every
training environment, the loggers' running sums and how many rows each log had.

Environments are not picklable in general (Box2D), so an environment's state is rebuilt:
:class:`ReplayableEnv` remembers how its current episode started (the reset seed, or the state
of every random generator in the env stack just before the reset) and the actions taken since;
restoring resets a fresh env the same way and replays those actions. Wrappers above it
(the history, the monitor) save their own small state directly.

The file is written to a temporary name and renamed, so a kill never leaves a half-written
checkpoint in place; a checksum catches any other damage.
"""

from __future__ import annotations

import copy
import hashlib
import os
import pickle
import random
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

MAGIC = b"GRL-CHECKPOINT-1\n"
CHECKPOINT_NAME = "checkpoint.pkl"


# ---------------------------------------------------------------------- environment state
def _generator_slots(env: gym.Env, max_depth: int = 8) -> dict[str, tuple[Any, str]]:
    """Where ``env``, its inner envs and the envs they own keep numpy Generators:
    ``{path: (owner, attribute)}``."""
    found: dict[str, tuple[Any, str]] = {}
    seen: set[int] = set()

    def visit(obj: Any, path: str, depth: int) -> None:
        if id(obj) in seen or depth > max_depth:
            return
        seen.add(id(obj))
        for name, value in vars(obj).items():
            if isinstance(value, np.random.Generator):
                found[f"{path}.{name}"] = (obj, name)
            elif isinstance(value, gym.Env):
                visit(value, f"{path}.{name}", depth + 1)

    visit(env, "env", 0)
    return found


def _generators(env: gym.Env) -> dict[str, np.random.Generator]:
    """Every numpy Generator of the env stack, by path."""
    return {path: getattr(owner, name) for path, (owner, name) in _generator_slots(env).items()}


class ReplayableEnv(gym.Wrapper):
    """Records what is needed to rebuild the current episode's state in a fresh env.

    Sits directly on the task (below any wrapper whose state is saved otherwise). Costs one
    list append per step.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._reset_seed: int | None = None
        self._reset_options: dict | None = None
        self._rng_states: dict[str, Any] = {}
        self._actions: list[Any] = []
        self._slots: dict[str, tuple[Any, str]] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._reset_seed = seed
        self._reset_options = copy.deepcopy(options) if options else None
        if seed is not None:
            self._rng_states = {}
            self._slots = None  # a seeded reset may replace the generators: look again later
        else:
            if self._slots is None:
                self._slots = _generator_slots(self.env)
            # ``bit_generator.state`` returns a fresh dict: no copy needed.
            self._rng_states = {
                path: getattr(owner, name).bit_generator.state
                for path, (owner, name) in self._slots.items()
            }
        self._actions = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self._actions.append(np.array(action, copy=True))
        return self.env.step(action)

    def get_state(self) -> dict[str, Any]:
        return {
            "reset_seed": self._reset_seed,
            "reset_options": self._reset_options,
            "rng_states": self._rng_states,
            "actions": list(self._actions),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Bring this (fresh) env to the saved point: same reset, same actions."""
        if state["reset_seed"] is None:
            generators = _generators(self.env)
            # A fresh env may create its generators lazily: seed once so that they exist.
            if set(state["rng_states"]) - set(generators):
                self.env.reset(seed=0)
                generators = _generators(self.env)
            missing = set(state["rng_states"]) - set(generators)
            if missing:
                raise ValueError(
                    f"checkpoint does not match the environment: no random generator at {sorted(missing)}"
                )
            for path, rng_state in state["rng_states"].items():
                generators[path].bit_generator.state = copy.deepcopy(rng_state)
        self.reset(seed=state["reset_seed"], options=state["reset_options"])
        if state["reset_seed"] is None:
            self._rng_states = state["rng_states"]
        for action in state["actions"]:
            self.step(action)


def wrapper_layers(env: gym.Env):
    """The wrappers of ``env``, outermost first (the bare env is not among them)."""
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


MONITOR_FIELDS = (
    "rewards",
    "needs_reset",
    "episode_returns",
    "episode_lengths",
    "episode_times",
    "total_steps",
)


def env_state(env: gym.Env) -> dict[str, Any]:
    """State of one training env built by ``make_env`` (Monitor -> History -> Replayable -> task)."""
    from stable_baselines3.common.monitor import Monitor

    from guided_rl.wrappers.history import HistoryObservation

    state: dict[str, Any] = {}
    for layer in wrapper_layers(env):
        if isinstance(layer, Monitor):
            state["monitor"] = {k: copy.deepcopy(getattr(layer, k)) for k in MONITOR_FIELDS}
        elif isinstance(layer, HistoryObservation):
            state["history"] = layer.get_state()
        elif isinstance(layer, ReplayableEnv):
            state["replay"] = layer.get_state()
    if "replay" not in state:
        raise ValueError("training envs must be built with ReplayableEnv to be checkpointed")
    return state


def restore_env_state(env: gym.Env, state: dict[str, Any]) -> None:
    """Inverse of :func:`env_state` on a freshly built env of the same config."""
    from stable_baselines3.common.monitor import Monitor

    from guided_rl.wrappers.history import HistoryObservation

    layers = list(wrapper_layers(env))
    # Innermost first: the replay rebuilds the task; the wrappers above then take their state.
    for layer in reversed(layers):
        if isinstance(layer, ReplayableEnv):
            layer.set_state(state["replay"])
        elif isinstance(layer, HistoryObservation):
            layer.set_state(state["history"])
        elif isinstance(layer, Monitor) and "monitor" in state:
            for key, value in state["monitor"].items():
                setattr(layer, key, copy.deepcopy(value))


# ---------------------------------------------------------------------- process RNG state
def rng_state(model) -> dict[str, Any]:
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "random": random.getstate(),
        "action_space": copy.deepcopy(model.action_space.np_random.bit_generator.state),
    }


def restore_rng_state(model, state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["random"])
    model.action_space.np_random.bit_generator.state = copy.deepcopy(state["action_space"])


# ---------------------------------------------------------------------- model state SB3 leaves out
# Attributes that ``model.save`` excludes but a resumed run needs: a recurrent policy's memory
# in each env's current episode (sb3-contrib's RecurrentPPO excludes ``_last_lstm_states``).
UNSAVED_MODEL_STATE = ("_last_lstm_states",)


def unsaved_model_state(model) -> dict[str, Any]:
    """The model's :data:`UNSAVED_MODEL_STATE` attributes that it has (set and not ``None``)."""
    return {
        name: getattr(model, name)
        for name in UNSAVED_MODEL_STATE
        if getattr(model, name, None) is not None
    }


def restore_unsaved_model_state(model, state: dict[str, Any]) -> None:
    """Put back what :func:`unsaved_model_state` took (an older checkpoint's empty dict: nothing)."""
    for name, value in state.items():
        setattr(model, name, value)


# ---------------------------------------------------------------------- file format
def write_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Atomically write ``payload`` (pickled, with a sha256 checksum) to ``path``."""
    body = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    digest = hashlib.sha256(body).hexdigest().encode()
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")  # unique to its writer
    try:
        with open(tmp, "wb") as f:
            f.write(MAGIC + digest + b"\n" + body)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)  # the previous checkpoint, if any, is untouched
        raise ValueError(f"cannot write checkpoint {path}: {err.strerror or err}") from None


def read_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint; a damaged or foreign file is a ``ValueError`` naming it."""
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise ValueError(f"cannot read checkpoint {path}: {err}") from None
    if not data.startswith(MAGIC):
        raise ValueError(f"checkpoint {path} is corrupt or not a guided_rl checkpoint (bad header)")
    rest = data[len(MAGIC) :]
    digest, sep, body = rest.partition(b"\n")
    if not sep or hashlib.sha256(body).hexdigest().encode() != digest:
        raise ValueError(f"checkpoint {path} is corrupt or half-written (checksum mismatch)")
    try:
        return pickle.loads(body)
    except Exception as err:  # noqa: BLE001 - any unpickling failure means a bad file
        raise ValueError(f"checkpoint {path} cannot be loaded: {err}") from None


def truncate_csv(path: Path, rows: int) -> None:
    """Keep the header and the first ``rows`` data rows of ``path`` (rows a kill left beyond
    the checkpoint are written again, identically, by the resumed run)."""
    if not path.exists():
        raise ValueError(f"{path} is missing: the run folder does not match its checkpoint")
    lines = path.read_bytes().splitlines(keepends=True)
    if len(lines) < rows + 1:
        raise ValueError(
            f"{path} has {len(lines) - 1} rows but the checkpoint expects {rows}: the run folder "
            "was modified"
        )
    path.write_bytes(b"".join(lines[: rows + 1]))


# ---------------------------------------------------------------------- the callback
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402


class Checkpointer(BaseCallback):
    """Save a checkpoint every ``interval`` steps, at an iteration boundary.

    On-policy: at the start of a rollout (the update is done, the next observation pending);
    off-policy: at the start of a collection (the last transition stored, its update done).
    ``stateful`` are the other callbacks whose ``get_state()`` goes into the checkpoint.
    """

    def __init__(self, path: Path, interval: int, config: dict, stateful: dict[str, Any]):
        super().__init__()
        self.path = Path(path)
        self.interval = interval
        self.config = config
        self.stateful = stateful
        self.next_checkpoint = interval

    def _on_rollout_start(self) -> None:
        if self.num_timesteps < self.next_checkpoint:
            return
        self.next_checkpoint = (self.num_timesteps // self.interval + 1) * self.interval
        self.save()

    def _on_step(self) -> bool:
        return True

    def save(self) -> None:
        import io

        model = self.model
        buffer = io.BytesIO()
        model.save(buffer)
        replay = getattr(model, "replay_buffer", None)
        callbacks = {name: cb.get_state() for name, cb in self.stateful.items()}
        rows: dict[str, int] = {}
        for state in callbacks.values():
            rows.update(state.get("rows", {}))
        payload = {
            "config": self.config,
            "num_timesteps": model.num_timesteps,
            "model": buffer.getvalue(),
            "replay_buffer": None
            if replay is None
            else pickle.dumps(replay, pickle.HIGHEST_PROTOCOL),
            "envs": [env_state(env) for env in self.training_env.envs],
            "unsaved_model_state": unsaved_model_state(model),
            "rng": rng_state(model),
            "callbacks": callbacks,
            "rows": rows,
            "next_checkpoint": self.next_checkpoint,
        }
        write_checkpoint(self.path, payload)
