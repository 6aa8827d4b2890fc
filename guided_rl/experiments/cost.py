"""What a sweep will cost on this machine, before it runs (``grl sweep --dry-run``).

The rate of a run (environment steps per second of one core) is measured by training a copy of
its setting for a few seconds in memory: nothing is written to the sweep's folder. It is timed
in the process's CPU time, not on the wall clock: the projection is in core-hours, and CPU time
does not count the time other processes (a sweep already running) take from the probe. Timed
on the wall clock with two trainings on a 2-core machine, a RockSample COPOS probe measured
about half the rate it trains at. Rates are
kept per machine in ``$GRL_CACHE_DIR/rates.json`` (default ``~/.cache/guided_rl``), keyed by
what changes the cost of a step (task, algorithm, regime, batch and network settings; not the
seed or the budget), so a second dry run is instant. ``--remeasure`` measures again.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from guided_rl.experiments.config import TrainConfig

CACHE_ENV = "GRL_CACHE_DIR"
#: on-policy: iterations timed after one warm-up iteration; off-policy: steps timed
_ON_POLICY_ITERATIONS = 1
_OFF_POLICY_STEPS = 400
_OFF_POLICY_WARMUP = 200


def cache_file() -> Path:
    root = os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "guided_rl"
    return Path(root) / "rates.json"


def machine() -> str:
    """A name for this machine's kind of core: rates measured on another one do not apply.

    It ends in the clock the rates were timed with (``cpu``), so that the cache's earlier
    wall-clock rates are measured again rather than reused."""
    core = platform.processor() or platform.machine()
    return f"{platform.node()}|{core}|{os.cpu_count()}|cpu"


def rate_key(config: TrainConfig) -> str:
    """What a step's cost depends on; seed, budget and bookkeeping intervals are left out."""
    fields = {
        "task": config.task,
        "algo": config.algo,
        "regime": config.regime,
        "n_envs": config.n_envs,
        "history": [config.history_length, config.include_flag, config.include_prev_action],
        "algo_kwargs": config.algo_kwargs,
        "env_kwargs": config.env_kwargs,
        "threads": config.threads,
    }
    return json.dumps(fields, sort_keys=True, default=repr)


def _load() -> dict[str, Any]:
    try:
        book = json.loads(cache_file().read_text())
    except (OSError, ValueError):
        return {}
    return book if isinstance(book, dict) else {}


def _store(book: dict[str, Any]) -> None:
    path = cache_file()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(book, indent=1, sort_keys=True))
        os.replace(tmp, path)
    except OSError:
        pass  # a cache that cannot be written only costs a measurement next time


def measure_rate(config: TrainConfig) -> float:
    """Steps per second of ``config``'s training on this machine (a few seconds, in memory)."""
    import torch

    from guided_rl.experiments.algorithms import ALGORITHMS
    from guided_rl.experiments.train import build

    torch.set_num_threads(config.threads)
    on_policy = ALGORITHMS[config.algo].on_policy
    probe = TrainConfig.from_dict({**config.to_dict(), "steps": 10**9})
    if not on_policy:  # time gradient steps, not the random warm-up of ``learning_starts``
        probe.algo_kwargs = {**probe.algo_kwargs, "learning_starts": _OFF_POLICY_WARMUP // 2}
    venv, model, guidance, _, _ = build(probe)
    callback = [guidance] if guidance is not None else []
    try:
        if on_policy:
            batch = model.n_steps * venv.num_envs
            warmup, timed = batch, batch * _ON_POLICY_ITERATIONS
        else:
            warmup, timed = _OFF_POLICY_WARMUP, _OFF_POLICY_STEPS
        model.learn(warmup, callback=callback)
        start = time.process_time()  # the core-seconds of this process (all its threads)
        model.learn(timed, callback=callback, reset_num_timesteps=False)
        return timed / max(time.process_time() - start, 1e-9)
    finally:
        venv.close()


@dataclass
class Cost:
    """Projected cost of a list of runs."""

    core_hours: float
    rates: dict[str, float]
    """rate key -> steps/s"""
    measured: int
    """how many rates were measured now (the others came from the cache)"""
    runs: dict[str, int] = field(default_factory=dict)
    """rate key -> how many of the projected runs train at that rate"""

    def wall_hours(self, workers: int) -> float:
        usable = max(1, min(workers, os.cpu_count() or 1))
        return self.core_hours / usable


def rate_config(config: TrainConfig) -> TrainConfig:
    """The config whose measured rate projects ``config``: itself, or for a student that
    trains its own teacher that teacher (the student cannot be measured before it exists)."""
    from guided_rl.experiments.train import own_teacher

    return own_teacher(config) if config.teacher_steps else config


def project(runs: list[tuple[TrainConfig, int]], remeasure: bool = False, echo=print) -> Cost:
    """Core-hours of ``runs`` (config, steps still to train), measuring each distinct setting
    once unless this machine's cache has it (each at the rate of :func:`rate_config`)."""
    keyed = [(rate_key(c), c, steps) for c, steps in ((rate_config(c), s) for c, s in runs)]
    counts = Counter(key for key, _, _ in keyed)
    book = _load()
    here = book.setdefault(machine(), {})
    rates: dict[str, float] = {}
    measured = 0
    for key, config, _ in keyed:
        if key in rates:
            continue
        if key not in here or remeasure:
            echo(f"measuring {config.task} {config.algo} {config.regime} ...")
            here[key] = measure_rate(config)
            measured += 1
            _store(book)
        rates[key] = float(here[key])
    seconds = sum(steps / rates[key] for key, _, steps in keyed)
    return Cost(core_hours=seconds / 3600.0, rates=rates, measured=measured, runs=dict(counts))


def steps_to_train(config: TrainConfig, out: Path) -> int:
    """Steps a sweep still has to train for this run folder: none when it is finished, from its
    last checkpoint when it resumes (approximated from ``progress.csv``), else all; a student's
    own teacher (``teacher_steps``) included."""
    from guided_rl.experiments.train import TEACHER_FOLDER, own_teacher, run_state

    state = run_state(out)
    if state == "finished":
        return 0
    teacher = 0
    if config.teacher_steps:
        teacher = steps_to_train(own_teacher(config), out / TEACHER_FOLDER)
    if state != "resumable":
        return config.steps + teacher
    try:
        last = (out / "progress.csv").read_text().strip().splitlines()[-1]
        step = int(float(last.split(",")[0]))
    except (OSError, ValueError, IndexError):
        return config.steps + teacher
    done = step - step % max(config.checkpoint_interval, 1)
    return max(config.steps - done, 0) + teacher
