"""``grl sweep --dry-run`` projects a sweep's core-hours from rates measured on this machine,
writes nothing into the sweep's folder, measures each setting once and counts only the steps
still to train."""

from __future__ import annotations

import json

import pytest

from guided_rl.cli import main
from guided_rl.experiments import cost
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import train

SWEEP = [
    "sweep",
    "--task",
    "guided_rl/RockSample-4-4-v0",
    "--algo",
    "trpo",
    "--regime",
    "partial",
    "--steps",
    "2000",
    "--set",
    "n_steps=100",
    "--n-envs",
    "2",
    "--seeds",
    "2",
]


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(cost.CACHE_ENV, str(tmp_path / "cache"))


def _projected_hours(text: str) -> float:
    line = next(row for row in text.splitlines() if row.startswith("projected cost:"))
    return float(line.split()[2])


def test_dry_run_measures_once_and_projects_from_the_rate(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main([*SWEEP, "--dry-run", "--out", str(out)]) == 0
    first = capsys.readouterr().out
    assert not out.exists(), "a dry run must not write into the sweep's folder"
    assert first.count("measuring ") == 1  # two seeds, one setting
    rates = json.loads(cost.cache_file().read_text())[cost.machine()]
    (rate,) = rates.values()
    assert rate > 0
    assert _projected_hours(first) == pytest.approx(2 * 2000 / rate / 3600, rel=0.01)

    assert main([*SWEEP, "--dry-run", "--out", str(out)]) == 0
    second = capsys.readouterr().out
    assert "measuring" not in second  # the cached rate
    assert _projected_hours(second) == _projected_hours(first)


def test_finished_runs_cost_nothing(tmp_path, capsys):
    out = tmp_path / "sweep"
    config = TrainConfig(
        task="guided_rl/RockSample-4-4-v0",
        algo="trpo",
        regime="partial",
        steps=2000,
        seed=0,
        n_envs=2,
        algo_kwargs={"n_steps": 100},
    )
    train(config, out / "RockSample-4-4" / "trpo-partial" / "seed0")
    assert main([*SWEEP, "--dry-run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "2 runs, 1 to train" in text
    (rate,) = json.loads(cost.cache_file().read_text())[cost.machine()].values()
    assert _projected_hours(text) == pytest.approx(2000 / rate / 3600, rel=0.01)


def test_rate_key_ignores_seed_and_budget_only():
    base = TrainConfig(task="guided_rl/RockSample-4-4-v0", algo="trpo", steps=1000, seed=0)
    same = TrainConfig(task="guided_rl/RockSample-4-4-v0", algo="trpo", steps=9000, seed=7)
    other = TrainConfig(
        task="guided_rl/RockSample-4-4-v0", algo="trpo", algo_kwargs={"n_steps": 64}
    )
    assert cost.rate_key(base) == cost.rate_key(same)
    assert cost.rate_key(base) != cost.rate_key(other)


def test_the_rate_is_timed_in_cpu_time_not_on_the_wall_clock(monkeypatch):
    # Core-hours are CPU time: a probe that shares its core with a running sweep must not
    # measure the others' share. Fake clocks: CPU time moves 2 s per reading, the wall 100 s.
    class Clock:
        def __init__(self, tick):
            self.now, self.tick = 0.0, tick

        def __call__(self):
            self.now += self.tick
            return self.now

    monkeypatch.setattr(cost.time, "process_time", Clock(2.0))
    monkeypatch.setattr(cost.time, "perf_counter", Clock(100.0))
    config = TrainConfig(
        task="guided_rl/RockSample-4-4-v0",
        algo="trpo",
        regime="partial",
        steps=2000,
        seed=0,
        n_envs=2,
        algo_kwargs={"n_steps": 100},
    )
    # One timed iteration of 2 x 100 steps between two readings of the CPU clock.
    assert cost.measure_rate(config) == pytest.approx(200 / 2.0)
