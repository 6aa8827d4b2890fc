"""Analysis of run folders: tables, curves, aggregate statistics and the ``grl report`` page.

Reads only the files of run folders (``config.json``, ``episodes.csv``, ``progress.csv``,
``summary.json``). Entry point: :func:`build_report`.
"""

from guided_rl.analysis.report import build_report
from guided_rl.analysis.runs import RunSet, find_runs, load_runs

__all__ = ["RunSet", "build_report", "find_runs", "load_runs"]
