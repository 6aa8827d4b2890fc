"""``grl sweep``: many runs, one single-threaded process each, on this machine or a Ray cluster.

Every run has its own folder ``OUT/<task>/<algo>-<regime>/seed<k>``. Rerunning a sweep skips
finished runs and resumes unfinished ones from their last checkpoint, so a sweep whose workers
were killed (or whose machine went down) is finished by running the same command again.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.lock import is_locked
from guided_rl.experiments.presets import short_name
from guided_rl.experiments.train import PACKAGE_FOLDER, run_state

BACKENDS = ("local", "ray")


@dataclass
class SweepRun:
    config: TrainConfig
    out: Path

    @property
    def name(self) -> str:
        c = self.config
        return f"{short_name(c.task)}/{c.algo}-{c.regime}/seed{c.seed}"


def plan(configs: list[TrainConfig], out: Path) -> list[SweepRun]:
    # Seed-major order: every cell gets its first seeds early, so a partial sweep is comparable.
    ordered = sorted(enumerate(configs), key=lambda ic: (ic[1].seed, ic[0]))
    runs = [
        SweepRun(c, out / short_name(c.task) / f"{c.algo}-{c.regime}" / f"seed{c.seed}")
        for _, c in ordered
    ]
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ValueError("the sweep lists the same task/algo/regime/seed twice")
    _check_runnable(configs)
    return runs


def finished_elsewhere(runs: list[SweepRun], tables: list[str | Path]) -> dict[str, str]:
    """``{run name: runs.csv}`` for the planned runs that a report's ``runs.csv`` already holds
    finished: the same task, algorithm, observability (the thesis's naming), seed and budget,
    and, where the file has a ``setting`` column, the same setting (an earlier report's file
    may lack it: then the other fields decide). Run folders do not travel between machines; a
    report's runs.csv does, so a sweep on a new machine trains only the seeds still missing.
    """
    from guided_rl.analysis.runs import read_runs_csv, run_setting, thesis_labels

    done: dict[tuple, tuple[str, str | None]] = {}
    for table in tables:
        frame = read_runs_csv(table)
        for row in frame[frame["finished"]].itertuples(index=False):
            key = (
                row.task,
                row.algorithm,
                row.observability,
                int(row.seed),
                int(float(row.budget)),
            )
            setting = getattr(row, "setting", None)
            done.setdefault(key, (str(table), setting if isinstance(setting, str) else None))
    found = {}
    for run in runs:
        c = run.config
        key = (*thesis_labels(c.task, c.algo, c.regime), c.seed, c.steps_with_own_teacher)
        if key in done:
            table, setting = done[key]
            if setting is None or setting == run_setting(c.to_dict()):
                found[run.name] = table
    return found


def _check_runnable(configs: list[TrainConfig]) -> None:
    """Fail before anything starts on an option that would stop runs at their start (a typo
    in ``--set`` or ``--env-set``); seeds do not matter, so each setting is checked once."""
    from guided_rl.experiments.train import check_runnable

    seen = set()
    for config in configs:
        key = json.dumps(
            # a distill run's teacher is checked for every seed: each has its own
            [config.task, config.algo, config.env_kwargs, config.algo_kwargs, config.teacher],
            sort_keys=True,
            default=repr,
        )
        if key not in seen:
            seen.add(key)
            check_runnable(config)


def _print(msg: str) -> None:
    print(msg, flush=True)


def run_sweep(
    configs: list[TrainConfig],
    out: str | Path,
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    echo: Callable[[str], None] = _print,
    finished_in: list[str | Path] = (),
) -> dict[str, str]:
    """Run every config; return ``{run name: "finished" | "failed: ..."}``.

    ``local``: at most ``workers`` processes at a time on this machine. ``ray``: one Ray task
    per run (1 CPU each) on the cluster at ``address`` (``host:port``); the run folders must be
    on a file system every node sees. Runs that a report's ``runs.csv`` in ``finished_in``
    holds finished (:func:`finished_elsewhere`) count as finished and are not trained.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    out = Path(out)
    runs = plan(configs, out)
    for run in runs:
        if run_state(run.out) != "new":
            # Refuse a sweep that would resume someone else's run, before starting anything.
            from guided_rl.experiments.train import _check_same_config

            _check_same_config(run.config, run.out)
    here = [r for r in runs if run_state(r.out) != "finished"]
    elsewhere = finished_elsewhere(here, list(finished_in))
    out.mkdir(parents=True, exist_ok=True)
    todo = [r for r in here if r.name not in elsewhere]
    status = {r.name: "finished" for r in runs if r not in todo}
    resumable = sum(run_state(r.out) == "resumable" for r in todo)
    where = (
        f" ({len(elsewhere)} of them in {', '.join(map(str, finished_in))})" if elsewhere else ""
    )
    echo(
        f"grl sweep: {len(runs)} runs, {len(status)} finished{where}, {len(todo)} to do "
        f"({resumable} to resume), backend {backend}"
    )
    if todo:
        runner = _run_local if backend == "local" else _run_ray
        runner(todo, workers, address, status, len(runs), echo, out)
    failed = [n for n, s in status.items() if s != "finished"]
    echo(
        f"grl sweep: {len(runs) - len(failed)}/{len(runs)} finished"
        + (f"; {len(failed)} failed, rerun the same command to resume them" if failed else "")
    )
    return status


def _progress(
    status: dict[str, str], total: int, name: str, outcome: str, started: float, echo
) -> None:
    done = sum(s == "finished" for s in status.values())
    echo(f"[{done}/{total}] {name}: {outcome} ({time.perf_counter() - started:.0f} s)")


def _summary_text(run: SweepRun) -> str:
    summary = json.loads((run.out / "summary.json").read_text())
    value = summary[
        "last40_discounted_return" if "RockSample" in run.config.task else "last40_return"
    ]
    return f"last-40 {value:.3f}"


# ---------------------------------------------------------------------- local processes
class SweepStopped(Exception):
    """SIGTERM or SIGINT stopped a sweep; its runs were stopped too and resume on a rerun."""

    def __init__(self, signum: int, stopped: int):
        self.signum = signum
        name = signal.Signals(signum).name
        super().__init__(
            f"stopped by {name}; {stopped} running run(s) stopped with it, each resumes from its "
            "last checkpoint: rerun the same command"
        )


def _raise_stop(signum: int, frame: Any) -> None:
    raise SweepStopped(signum, 0)


def _stop_children(active: dict, grace: float = 60.0) -> None:
    """SIGTERM every child, wait for it (SIGKILL after ``grace`` seconds): nobody is orphaned."""
    for proc in active:
        if proc.poll() is None:
            proc.terminate()
    deadline = time.monotonic() + grace
    for proc in active:
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _run_local(todo: list[SweepRun], workers: int, address, status, total, echo, out) -> None:
    previous = {sig: signal.signal(sig, _raise_stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    active: dict[subprocess.Popen, tuple[SweepRun, float, Path]] = {}
    try:
        _run_local_loop(todo, workers, status, total, echo, out, active)
    except (SweepStopped, KeyboardInterrupt) as stop:
        for sig in previous:  # a second signal must not interrupt the clean-up
            signal.signal(sig, signal.SIG_IGN)
        running = sum(proc.poll() is None for proc in active)
        _stop_children(active)
        signum = stop.signum if isinstance(stop, SweepStopped) else signal.SIGINT
        raise SweepStopped(signum, running) from None
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _run_local_loop(todo, workers, status, total, echo, out, active) -> None:
    configs_dir = out / ".sweep"
    configs_dir.mkdir(parents=True, exist_ok=True)
    pending = list(todo)
    while pending or active:
        while pending and len(active) < workers:
            run = pending.pop(0)
            holder = is_locked(run.out)
            if holder:  # another grl train or sweep is writing it: never a second writer
                status[run.name] = f"skipped: in use by {holder}"
                _progress(status, total, run.name, status[run.name], time.perf_counter(), echo)
                continue
            cfg = configs_dir / (run.name.replace("/", "__") + ".json")
            cfg.write_text(json.dumps(run.config.to_dict(), indent=2))
            log = run.out.parent / f"{run.out.name}.log"
            run.out.parent.mkdir(parents=True, exist_ok=True)
            with open(log, "ab") as handle:
                proc = subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "guided_rl.cli",
                        "train",
                        "--config",
                        str(cfg),
                        "--no-progress",
                        "--out",
                        str(run.out),
                    ],
                    stdout=handle,
                    stderr=subprocess.STDOUT,
                    env=_same_code_env(),
                )
            active[proc] = (run, time.perf_counter(), log)
        time.sleep(0.2)
        for proc in [p for p in active if p.poll() is not None]:
            run, started, log = active.pop(proc)
            if proc.returncode == 0 and run_state(run.out) == "finished":
                status[run.name] = "finished"
                outcome = _summary_text(run)
            else:
                status[run.name] = f"failed: exit code {proc.returncode}, see {log}"
                outcome = status[run.name]
            _progress(status, total, run.name, outcome, started, echo)


def _same_code_env() -> dict[str, str]:
    """The environment of a sweep's trainings: they import the guided_rl this sweep runs.
    ``python -m`` would put the current folder first on ``sys.path``, so a sweep started in
    one checkout with another one's code (a campaign's worktree) would train that folder's
    working tree; ``PYTHONSAFEPATH`` leaves it out and ``PYTHONPATH`` names this code."""
    env = dict(os.environ)
    here = str(PACKAGE_FOLDER.parent)
    env["PYTHONPATH"] = os.pathsep.join([here, *filter(None, [env.get("PYTHONPATH")])])
    env["PYTHONSAFEPATH"] = "1"
    return env


# ---------------------------------------------------------------------- ray
def _train_remote(config_dict: dict, out: str) -> dict:
    import torch

    from guided_rl.experiments.train import train

    torch.set_num_threads(1)
    return train(TrainConfig.from_dict(config_dict), out)


def check_ray_address(address: str, timeout: float = 3.0) -> None:
    """Fail fast with a clear message when nothing listens at ``host:port``."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"Ray address must be host:port, got {address!r}")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout):
            pass
    except OSError as err:
        raise ValueError(f"no Ray cluster reachable at {address}: {err}") from None


def _run_ray(todo: list[SweepRun], workers: int, address, status, total, echo, out) -> None:
    if not address:
        # A Ray started here serves this machine only: keep it on the loopback interface.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install 'guided-rl[ray]'") from None
    if address:
        check_ray_address(address)
    ray.init(
        address=address,
        ignore_reinit_error=True,
        log_to_driver=False,
        logging_level="WARNING",  # no "Connecting to existing Ray cluster" lines on stderr
        **({} if address else {"num_cpus": workers, "include_dashboard": False}),
    )
    # The handler only notes the signal: an exception raised inside Ray's own signal check
    # would reach us wrapped in another one. The loop below looks at the note twice a second.
    received: list[int] = []
    previous = {
        sig: signal.signal(sig, lambda signum, frame: received.append(signum))
        for sig in (signal.SIGTERM, signal.SIGINT)
    }
    refs: dict = {}
    try:
        # A killed worker is retried; the retry resumes the run from its last checkpoint.
        remote = ray.remote(num_cpus=1, max_retries=3)(_train_remote)
        started = time.perf_counter()
        refs = {remote.remote(r.config.to_dict(), str(r.out.resolve())): r for r in todo}
        while refs:
            if received:
                raise SweepStopped(received[0], 0)
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
            if not ready:
                continue  # wake up now and then, so that a signal is handled promptly
            run = refs.pop(ready[0])
            try:
                ray.get(ready[0])
                status[run.name] = "finished"
                outcome = _summary_text(run)
            except Exception as err:  # noqa: BLE001 - report and go on with the others
                status[run.name] = f"failed: {type(err).__name__}: {str(err).splitlines()[0]}"
                outcome = status[run.name]
            _progress(status, total, run.name, outcome, started, echo)
    except (SweepStopped, KeyboardInterrupt) as stop:
        for sig in previous:  # a second signal must not interrupt the clean-up
            signal.signal(sig, signal.SIG_IGN)
        running = _cancel_ray_runs(ray, refs)
        signum = stop.signum if isinstance(stop, SweepStopped) else signal.SIGINT
        raise SweepStopped(signum, running) from None
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        ray.shutdown()


def _cancel_ray_runs(ray, refs: dict, grace: float = 60.0) -> int:
    """Stop the sweep's Ray tasks: a KeyboardInterrupt in each running ``grl train`` (it stops
    between two steps and releases its run folder; it resumes from its last checkpoint), queued
    ones are dropped; after ``grace`` seconds a task's worker is killed. Returns how many of
    them had started their run."""
    for ref in refs:
        ray.cancel(ref, force=False)
    deadline = time.monotonic() + grace
    for ref in refs:
        try:
            ray.get(ref, timeout=max(0.1, deadline - time.monotonic()))
        except ray.exceptions.GetTimeoutError:
            ray.cancel(ref, force=True)
        except Exception:  # noqa: BLE001 - cancelled, or stopped with an error: stopped
            pass
    return sum(run_state(run.out) in ("resumable", "started") for run in refs.values())
