"""``grl status``: where each run of a campaign stands, read from its folder alone.

A long sweep leaves run folders in every state: finished, training now, stopped at a checkpoint
(a session ended, a machine went down), or only planned. ``grl status RUNS...`` says which, how
far each has come against its budget (a distill student's own teacher counted, as in its
budget), its last-40 score so far, the rate of its current (or last) process and, for a run that
is training, when it should finish. It reads files only, beside a running sweep: a run's lock is
probed without waiting (:func:`~guided_rl.experiments.lock.is_locked`), never held.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from guided_rl.experiments.lock import is_locked
from guided_rl.experiments.tasks import task_defaults

#: the folder of a student's own teacher inside its run folder
TEACHER_FOLDER = "teacher"


@dataclass(frozen=True)
class RunStatus:
    """One run folder's state (:func:`run_status`)."""

    path: Path
    state: str  # finished, running, stopped, not started
    holder: str | None  # "process 123" while running
    phase: str  # "teacher" while a student's own teacher trains, else ""
    step: int  # environment steps done, a student's teacher included
    budget: int  # the steps it will have done when finished
    last40: float | None  # the task's metric over the last 40 training episodes so far
    rate: float | None  # steps per second of its current (or last) process, recently
    teacher_only: bool = False  # step and budget are its own teacher's: the student not yet set

    @property
    def eta_s(self) -> float | None:
        """Seconds to the end of the budget at ``rate`` (running runs only)."""
        if self.state != "running" or not self.rate:
            return None
        return max(self.budget - self.step, 0) / self.rate


def _rows(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV file (none if it does not exist)."""
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


#: the window of a run's recent rate: its steps over (about) the last five minutes
RATE_WINDOW_S = 300.0


def _recent_rate(rows: list[dict[str, str]]) -> float | None:
    """Steps per second of one process over its last :data:`RATE_WINDOW_S` seconds (SB3's
    ``time/total_timesteps`` and ``time/time_elapsed``), its whole life if shorter, else its
    ``time/fps``. Recent, so that an ETA follows what the machine does now."""
    points = [
        (_number(r.get("time/time_elapsed")), _number(r.get("time/total_timesteps"))) for r in rows
    ]
    points = [(t, n) for t, n in points if t is not None and n is not None]
    if len(points) >= 2:
        end_t, end_n = points[-1]
        start_t, start_n = next(
            (p for p in reversed(points[:-1]) if end_t - p[0] >= RATE_WINDOW_S), points[0]
        )
        if end_t > start_t:
            return (end_n - start_n) / (end_t - start_t)
    return _number(rows[-1].get("time/fps")) if rows else None


def _number(text: str | None) -> float | None:
    try:
        value = float(text) if text not in (None, "") else math.nan
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _config(folder: Path) -> dict:
    return json.loads((folder / "config.json").read_text())


def sb3_segments(folder: Path) -> list[Path]:
    """The ``progress.csv`` files of SB3's logger in a run folder, oldest first: each start of
    the process logs into its own ``sb3/from-<step>/`` (``train.run_sb3_logger``), and a
    process starts from the latest checkpoint, so the starting steps order the segments."""
    segments = (folder / "sb3").glob("from-*/progress.csv")
    return sorted(segments, key=lambda path: int(path.parent.name.removeprefix("from-")))


def _progress(folder: Path, config: dict) -> tuple[int, float | None, float | None]:
    """Steps logged, the last-40 score and the newest process's rate of one training folder
    (``config``: its config.json)."""
    metric = task_defaults(config.get("task", "")).metric
    rows = _rows(folder / "progress.csv")
    row = rows[-1] if rows else {}
    step = int(_number(row.get("step")) or 0)
    last40 = _number(row.get(f"last40_{metric}"))
    segments = sb3_segments(folder)  # the newest one is the current process's
    rate = _recent_rate(_rows(segments[-1])) if segments else None
    return step, last40, rate


def _teacher_first(folder: Path) -> RunStatus:
    """A student whose own teacher trains: ``grl train`` writes the student's ``config.json``
    once its teacher is done, so until then the folder holds the teacher alone, which holds
    the lock, and the budget known is the teacher's (the student's comes on top)."""
    teacher = folder / TEACHER_FOLDER
    config = _config(teacher)
    steps = int(config.get("steps") or 0)
    holder = is_locked(teacher)
    step, last40, rate = _progress(teacher, config)
    progressed = step or (teacher / "checkpoint.pkl").is_file()
    state = "running" if holder else "stopped" if progressed else "not started"
    return RunStatus(folder, state, holder, "teacher", step, steps, last40, rate, teacher_only=True)


def run_status(folder: str | Path) -> RunStatus:
    """The state of the run in ``folder`` (a folder with a ``config.json``, or a student's
    folder that holds only its own teacher so far)."""
    folder = Path(folder)
    if not (folder / "config.json").is_file():
        return _teacher_first(folder)
    config = _config(folder)
    steps = int(config.get("steps") or 0)
    own_teacher = int(config.get("teacher_steps") or 0) if not config.get("teacher") else 0
    holder = is_locked(folder)
    finished = (folder / "summary.json").is_file()
    phase, step, last40, rate = "", 0, None, None
    teacher = folder / TEACHER_FOLDER
    if own_teacher and not (teacher / "summary.json").is_file() and not finished:
        phase = "teacher"
        if (teacher / "config.json").is_file():
            step, last40, rate = _progress(teacher, _config(teacher))
    else:
        step, last40, rate = _progress(folder, config)
        step += own_teacher
    if finished:
        state = "finished"
    elif holder:
        state = "running"
    elif step or (folder / "checkpoint.pkl").is_file() or (teacher / "checkpoint.pkl").is_file():
        state = "stopped"
    else:
        state = "not started"
    return RunStatus(folder, state, holder, phase, step, steps + own_teacher, last40, rate)


def find_run_folders(paths: list[str | Path]) -> list[Path]:
    """Run folders (with a ``config.json``) under ``paths``, sorted; a student's own teacher is
    part of its student's run, and the sweep's plan folder (``.sweep``) is not a run."""
    found: set[Path] = set()
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise ValueError(f"run path does not exist: {path}")
        if (path / "config.json").is_file() or (path / TEACHER_FOLDER / "config.json").is_file():
            found.add(path)
            continue
        for config in path.rglob("config.json"):
            folder = config.parent
            if ".sweep" in folder.relative_to(path).parts:
                continue
            # a student's own teacher is part of its student's run, configured or not yet
            found.add(folder.parent if folder.name == TEACHER_FOLDER else folder)
    if not found:
        raise ValueError(f"no run folder (with a config.json) under {', '.join(map(str, paths))}")
    return sorted(found)


def _duration(seconds: float) -> str:
    if seconds < 60:
        return "a minute"
    minutes = int(round(seconds / 60))
    return f"{minutes // 60}h{minutes % 60:02d}" if minutes >= 60 else f"{minutes} min"


def status_line(status: RunStatus, root: Path | None = None) -> str:
    """One line of ``grl status``: path, state, steps against budget, score, rate, ETA."""
    name = status.path.relative_to(root) if root is not None else status.path
    share = status.step / status.budget if status.budget else 0.0
    state = status.state + (f" ({status.holder})" if status.holder else "")
    steps = f"{status.step:,}/{status.budget:,} steps ({share:.0%})"
    if status.teacher_only:
        steps += " of its own teacher (the student's come after)"
    elif status.phase:
        steps += f", its {status.phase} training"
    parts = [f"{name}", state, steps]
    if status.last40 is not None:
        parts.append(f"last-40 {status.last40:.2f}")
    if status.rate:
        parts.append(f"{status.rate:,.0f} steps/s")
    if status.eta_s is not None:
        done = "teacher done" if status.teacher_only else "done"
        parts.append(f"{done} in about {_duration(status.eta_s)}")
    return "  ".join(parts)


def status_report(paths: list[str | Path]) -> list[str]:
    """``grl status``'s lines: one per run folder under ``paths``, then the count per state."""
    folders = find_run_folders(paths)
    # one tree of runs: its runs named relative to it (a run given itself keeps its path)
    root = Path(paths[0]) if len(paths) == 1 and Path(paths[0]) not in folders else None
    statuses = [run_status(folder) for folder in folders]
    lines = [status_line(s, root) for s in statuses]
    counts: dict[str, int] = {}
    for s in statuses:
        counts[s.state] = counts.get(s.state, 0) + 1
    order = ("finished", "running", "stopped", "not started")
    total = f"{len(statuses)} run{'s' * (len(statuses) != 1)}"
    lines.append(f"{total}: " + ", ".join(f"{counts[k]} {k}" for k in order if k in counts))
    return lines
