import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from guided_rl.cli import main
from guided_rl.experiments.checkpoint import CHECKPOINT_NAME
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.presets import PRESETS, get_preset
from guided_rl.experiments.sweep import check_ray_address

GRID = [
    "--task",
    "guided_rl/RockSample-4-4-v0",
    "--algo",
    "trpo",
    "--regime",
    "guided",
    "--regime",
    "partial",
    "--seeds",
    "1",
    "--steps",
    "6000",
    "--set",
    "n_steps=250",
    "--checkpoint-interval",
    "500",
]


def sweep_cmd(out, *extra):
    return [
        sys.executable,
        "-m",
        "guided_rl.cli",
        "sweep",
        *GRID,
        "--workers",
        "2",
        "--out",
        str(out),
        *extra,
    ]


def test_presets_cover_the_thesis_tables():
    t46 = get_preset("table4.6")
    runs = t46.runs()
    assert len(runs) == 2 * 5 * 50
    assert {(r.algo, r.regime) for r in runs} == {
        ("copos", "full"),
        ("trpo", "full"),
        ("copos", "partial"),
        ("trpo", "partial"),
        ("copos", "guided"),
    }
    budgets = {r.task: r.steps for r in runs}
    assert budgets == {
        "guided_rl/RockSample-4-4-v0": 3_000_000,
        "guided_rl/RockSample-5-7-v0": 10_000_000,
    }
    t44 = get_preset("table4.4").runs()
    assert sum(r.algo == "sac" for r in t44) == 2 * 20  # SAC: 20 seeds in table 4.4
    assert {r.env_kwargs["version"] for r in get_preset("table4.5").runs()} == {"v4"}
    assert len(get_preset("table4.5").runs(seeds=1)) == 6 * 10
    scaled = get_preset("noisy").runs(seeds=3, steps_scale=0.01)
    assert len(scaled) == 6 and {r.steps for r in scaled} == {50_000}
    assert set(PRESETS) == {"table4.4", "table4.5", "table4.6", "noisy", "methods"}


def test_unknown_preset_and_bad_scale(tmp_path, capsys):
    assert main(["sweep", "--preset", "table4.7", "--out", str(tmp_path)]) == 2
    assert "unknown preset 'table4.7'" in capsys.readouterr().err
    assert (
        main(["sweep", "--preset", "table4.6", "--steps-scale", "-1", "--out", str(tmp_path)]) == 2
    )
    assert "--steps-scale" in capsys.readouterr().err


def test_sweep_with_a_killed_worker_finishes_on_rerun(tmp_path):
    out = tmp_path / "sweep"
    victim = out / "RockSample-4-4" / "trpo-guided" / "seed0"
    proc = subprocess.Popen(
        sweep_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    deadline = time.time() + 120
    while not (victim / CHECKPOINT_NAME).exists():
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.02)
    pids = subprocess.run(
        ["pgrep", "-f", f"out {victim}$"], capture_output=True, text=True
    ).stdout.split()
    assert pids, "the worker of the victim run was not found"
    for pid in pids:
        os.kill(int(pid), signal.SIGKILL)
    output, _ = proc.communicate(timeout=300)
    assert proc.returncode == 1, output
    assert "1 failed" in output
    assert not (victim / "summary.json").exists()

    rerun = subprocess.run(sweep_cmd(out), capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stdout
    assert "1 finished, 1 to do (1 to resume)" in rerun.stdout
    # nothing lost: the resumed run logged what an uninterrupted run logs
    reference = tmp_path / "reference"
    config = TrainConfig.load(victim / "config.json")
    from guided_rl.experiments.train import train

    train(config, reference)
    for name in ("episodes.csv", "progress.csv"):
        assert (victim / name).read_text() == (reference / name).read_text()
    # every run finished exactly once: a third sweep has nothing to do
    third = subprocess.run(sweep_cmd(out), capture_output=True, text=True, timeout=300)
    assert "2 finished, 0 to do" in third.stdout


def test_a_sweeps_trainings_import_the_sweeps_own_code(tmp_path):
    """Started in a folder that holds another guided_rl (a checkout whose working tree is not
    the code meant), the sweep's trainings still run the code of the sweep itself."""
    import json

    import guided_rl

    decoy = tmp_path / "checkout" / "guided_rl"
    decoy.mkdir(parents=True)
    (decoy / "__init__.py").write_text(
        "raise ImportError('the working tree of another checkout')\n"
    )
    out = tmp_path / "sweep"
    argv = sweep_cmd(out)
    argv[argv.index("guided") - 1 : argv.index("guided") + 1] = []  # one run: partial
    argv[argv.index("6000")] = "500"
    argv.insert(1, "-P")  # the sweep itself leaves the current folder off its path
    code = str(Path(guided_rl.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": code}  # the sweep runs the code under test
    env.pop("PYTHONSAFEPATH", None)
    done = subprocess.run(
        argv, cwd=decoy.parent, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stdout + done.stderr
    run = out / "RockSample-4-4" / "trpo-partial" / "seed0"
    system = json.loads((run / "config.json").read_text())["_meta"]["system"]
    assert system["code_path"] == str(Path(guided_rl.__file__).resolve().parent)


def test_missing_ray_address_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(ValueError, match="no Ray cluster reachable at 127.0.0.1:9"):
        check_ray_address("127.0.0.1:9", timeout=0.5)
    rc = main(
        ["sweep", *GRID, "--backend", "ray", "--address", "127.0.0.1:9", "--out", str(tmp_path)]
    )
    assert rc == 2 and "no Ray cluster reachable" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing started, nothing written


def test_ray_backend_matches_local_backend_and_stops_on_sigterm(tmp_path):
    pytest.importorskip("ray")
    port = 26379
    ray_bin = os.path.join(os.path.dirname(sys.executable), "ray")
    # A throwaway token (Ray 2.61 requires one) and a single-machine Ray bound to 127.0.0.1.
    env = {
        **os.environ,
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        "RAY_AUTH_TOKEN": "grl-test-" + os.urandom(16).hex(),
    }
    subprocess.run(
        [
            ray_bin,
            "start",
            "--head",
            "--node-ip-address=127.0.0.1",
            f"--port={port}",
            "--num-cpus=2",
            "--include-dashboard=false",
            "--disable-usage-stats",
        ],
        check=True,
        capture_output=True,
        env=env,
        timeout=300,
    )
    try:
        small = [*GRID[:-6], "--steps", "1500", "--set", "n_steps=250"]
        local, remote = tmp_path / "local", tmp_path / "ray"
        base = [sys.executable, "-m", "guided_rl.cli", "sweep", *small]
        subprocess.run([*base, "--out", str(local)], check=True, capture_output=True, env=env)
        r = subprocess.run(
            [*base, "--backend", "ray", "--address", f"127.0.0.1:{port}", "--out", str(remote)],
            capture_output=True,
            text=True,
            env=env,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        assert "2/2 finished" in r.stdout
        for run in ("trpo-guided", "trpo-partial"):
            a = local / "RockSample-4-4" / run / "seed0" / "episodes.csv"
            b = remote / "RockSample-4-4" / run / "seed0" / "episodes.csv"
            assert a.read_text() == b.read_text(), run
        _sigterm_stops_the_ray_runs(base, port, env, tmp_path / "stopped")
    finally:
        subprocess.run([ray_bin, "stop", "--force"], capture_output=True, env=env, timeout=300)


def _stopped_output(proc) -> tuple[str, str]:
    """A failing check's message: the sweep's output, after killing it (it would run on, and
    ``communicate`` would wait for it)."""
    proc.kill()
    return proc.communicate(timeout=60)


def _sigterm_stops_the_ray_runs(base, port, env, out):
    """SIGTERM on a Ray sweep stops its running tasks (their folders are released and resume),
    exits non-zero with one line and no traceback, and leaves each run a checkpoint to resume."""
    from guided_rl.experiments.lock import is_locked

    long = [*base[:-4], "--steps", "200000", "--set", "n_steps=250", "--checkpoint-interval", "500"]
    cmd = [*long, "--backend", "ray", "--address", f"127.0.0.1:{port}", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    runs = [out / "RockSample-4-4" / r / "seed0" for r in ("trpo-guided", "trpo-partial")]
    deadline = time.time() + 600  # Ray's workers start slowly on a loaded machine
    while not all((r / CHECKPOINT_NAME).exists() for r in runs):
        assert proc.poll() is None and time.time() < deadline, _stopped_output(proc)
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "stopped by SIGTERM; 2 running run(s) stopped with it" in err
    assert "Traceback" not in err and err.strip().count("\n") == 0, err
    deadline = time.time() + 60  # the cancelled tasks let go of their folders
    while any(is_locked(r) for r in runs):
        assert time.time() < deadline, [is_locked(r) for r in runs]
        time.sleep(0.5)
    assert all((r / CHECKPOINT_NAME).exists() and not (r / "summary.json").exists() for r in runs)


def test_preset_copos_runs_in_safe_mode_unless_overridden():
    runs = get_preset("table4.6").runs(seeds=1, tasks=["RockSample-4-4"])
    assert {r.algo_kwargs.get("mode") for r in runs if r.algo == "copos"} == {"safe"}
    assert all("mode" not in r.algo_kwargs for r in runs if r.algo == "trpo")
    faithful = get_preset("table4.6").runs(
        seeds=1, algos=["copos"], algo_kwargs={"mode": "faithful", "n_steps": 1000}
    )
    assert {(r.algo_kwargs["mode"], r.algo_kwargs["n_steps"]) for r in faithful} == {
        ("faithful", 1000)
    }


def test_sweep_env_set_merges_over_the_preset_task_options(tmp_path, capsys):
    runs = get_preset("table4.5").runs(
        seeds=1, tasks=["Hopper-POMDP"], env_kwargs={"terminate_when_unhealthy": False}
    )
    assert {tuple(sorted(r.env_kwargs.items())) for r in runs} == {
        (("terminate_when_unhealthy", False), ("version", "v4"))
    }
    argv = [
        "sweep",
        "--preset",
        "table4.4",
        "--algo",
        "copos",
        "--seeds",
        "1",
        "--dry-run",
        "--no-cost",
    ]
    assert main([*argv, "--env-set", "blind_fill=hold", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    # A typo in a task option or a hyperparameter is named before any run starts.
    assert main([*argv, "--env-set", "blind_fil=hold", "--out", str(tmp_path / "typo")]) == 2
    assert "no option 'blind_fil' (did you mean 'blind_fill'?)" in capsys.readouterr().err
    assert main([*argv, "--set", "n_stepz=10", "--out", str(tmp_path / "typo")]) == 2
    assert "copos has no parameter 'n_stepz' (did you mean 'n_steps'?)" in capsys.readouterr().err
    assert not (tmp_path / "typo").exists()


def test_a_new_machine_trains_only_the_seeds_a_reports_runs_csv_lacks(tmp_path, capsys):
    """Run folders do not travel, a report's runs.csv does: ``--finished-in`` skips the runs
    it holds finished with the same setting, and trains the rest."""
    import pandas as pd

    from guided_rl.analysis import build_report

    tiny = ["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--regime", "partial",
            "--steps", "1000", "--set", "n_steps=250", "--workers", "1"]  # fmt: skip
    first = tmp_path / "first"
    assert main(["sweep", *tiny, "--seeds", "1", "--out", str(first)]) == 0
    build_report([first], tmp_path / "report", n_boot=20)
    runs_csv = tmp_path / "report" / "runs.csv"
    assert pd.read_csv(runs_csv)["setting"].str.contains('"steps": 1000').all()
    capsys.readouterr()

    later = tmp_path / "later"
    assert (
        main(["sweep", *tiny, "--seeds", "2", "--finished-in", str(runs_csv), "--out", str(later)])
        == 0
    )
    out = capsys.readouterr().out
    assert f"2 runs, 1 finished (1 of them in {runs_csv}), 1 to do" in out
    assert not (later / "RockSample-4-4" / "trpo-partial" / "seed0").exists()
    assert (later / "RockSample-4-4" / "trpo-partial" / "seed1" / "summary.json").exists()

    # another setting (here a hyperparameter) is another run: nothing is skipped
    argv = [
        "sweep",
        *tiny,
        "--seeds",
        "1",
        "--finished-in",
        str(runs_csv),
        "--dry-run",
        "--no-cost",
    ]
    assert main([*argv, "--out", str(tmp_path / "dry")]) == 0
    assert "finished in" in capsys.readouterr().out
    assert main([*argv, "--set", "target_kl=0.02", "--out", str(tmp_path / "dry")]) == 0
    assert "finished in" not in capsys.readouterr().out
    # a runs.csv of an earlier report, without the setting column: task, seed and budget decide
    pd.read_csv(runs_csv).drop(columns=["setting"]).to_csv(tmp_path / "old.csv", index=False)
    assert main([*argv[:-3], str(tmp_path / "old.csv"), "--dry-run", "--no-cost", "--set",
                 "target_kl=0.02", "--out", str(tmp_path / "dry")]) == 0  # fmt: skip
    assert "finished in" in capsys.readouterr().out

    # a file that is not a runs.csv: one line, before anything is written
    (tmp_path / "notes.csv").write_text("a,b\n1,2\n")
    bad = tmp_path / "bad"
    assert (
        main(["sweep", *tiny, "--finished-in", str(tmp_path / "notes.csv"), "--out", str(bad)]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a report's runs.csv (lacks task, algorithm" in err[0]
    assert not bad.exists()
