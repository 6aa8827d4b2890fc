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
    rate: float | None  # steps per second of its current (or last) process

    @property
    def eta_s(self) -> float | None:
        """Seconds to the end of the budget at ``rate`` (running runs only)."""
        if self.state != "running" or not self.rate:
            return None
        return max(self.budget - self.step, 0) / self.rate


def _last_row(path: Path) -> dict[str, str] | None:
    """The last row of a CSV file (``None`` if it has none)."""
    if not path.is_file():
        return None
    with path.open(newline="") as handle:
        row = None
        for row in csv.DictReader(handle):  # noqa: B007 (the last one is kept)
            pass
    return row


def _number(text: str | None) -> float | None:
    try:
        value = float(text) if text not in (None, "") else math.nan
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _progress(folder: Path) -> tuple[int, float | None, float | None]:
    """Steps logged, the last-40 score and the newest process's rate of one training folder."""
    config = json.loads((folder / "config.json").read_text())
    metric = task_defaults(config.get("task", "")).metric
    row = _last_row(folder / "progress.csv") or {}
    step = int(_number(row.get("step")) or 0)
    last40 = _number(row.get(f"last40_{metric}"))
    segments = sorted((folder / "sb3").glob("from-*/progress.csv"), key=lambda p: p.stat().st_mtime)
    # the newest process's own rate (SB3's fps counts from where that process began)
    rate = _number((_last_row(segments[-1]) or {}).get("time/fps")) if segments else None
    return step, last40, rate


def run_status(folder: str | Path) -> RunStatus:
    """The state of the run in ``folder`` (a folder with a ``config.json``)."""
    folder = Path(folder)
    config = json.loads((folder / "config.json").read_text())
    steps = int(config.get("steps") or 0)
    own_teacher = int(config.get("teacher_steps") or 0) if not config.get("teacher") else 0
    holder = is_locked(folder)
    finished = (folder / "summary.json").is_file()
    phase, step, last40, rate = "", 0, None, None
    teacher = folder / TEACHER_FOLDER
    if own_teacher and not (teacher / "summary.json").is_file() and not finished:
        phase = "teacher"
        if (teacher / "config.json").is_file():
            step, last40, rate = _progress(teacher)
    else:
        step, last40, rate = _progress(folder)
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
        if (path / "config.json").is_file():
            found.add(path)
            continue
        for config in path.rglob("config.json"):
            folder = config.parent
            own_teacher = (
                folder.name == TEACHER_FOLDER and (folder.parent / "config.json").is_file()
            )
            if ".sweep" not in folder.relative_to(path).parts and not own_teacher:
                found.add(folder)
    if not found:
        raise ValueError(f"no run folder (with a config.json) under {', '.join(map(str, paths))}")
    return sorted(found)


def _duration(seconds: float) -> str:
    minutes = int(round(seconds / 60))
    return f"{minutes // 60}h{minutes % 60:02d}" if minutes >= 60 else f"{minutes} min"


def status_line(status: RunStatus, root: Path | None = None) -> str:
    """One line of ``grl status``: path, state, steps against budget, score, rate, ETA."""
    name = status.path.relative_to(root) if root is not None else status.path
    share = status.step / status.budget if status.budget else 0.0
    state = status.state + (f" ({status.holder})" if status.holder else "")
    parts = [f"{name}", state, f"{status.step:,}/{status.budget:,} steps ({share:.0%})"]
    if status.phase:
        parts.append(f"its {status.phase} training")
    if status.last40 is not None:
        parts.append(f"last-40 {status.last40:.2f}")
    if status.rate:
        parts.append(f"{status.rate:,.0f} steps/s")
    if status.eta_s is not None:
        parts.append(f"done in about {_duration(status.eta_s)}")
    return "  ".join(parts)


def status_report(paths: list[str | Path]) -> list[str]:
    """``grl status``'s lines: one per run folder under ``paths``, then the count per state."""
    folders = find_run_folders(paths)
    one_tree = len(paths) == 1 and not (Path(paths[0]) / "config.json").is_file()
    root = Path(paths[0]) if one_tree else None
    statuses = [run_status(folder) for folder in folders]
    lines = [status_line(s, root) for s in statuses]
    counts: dict[str, int] = {}
    for s in statuses:
        counts[s.state] = counts.get(s.state, 0) + 1
    order = ("finished", "running", "stopped", "not started")
    total = f"{len(statuses)} run{'s' * (len(statuses) != 1)}"
    lines.append(f"{total}: " + ", ".join(f"{counts[k]} {k}" for k in order if k in counts))
    return lines
