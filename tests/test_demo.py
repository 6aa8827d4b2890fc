"""`grl demo` (what `make demo` runs) on a tiny budget: two runs, the guidance shown, the
test returns printed."""

import pandas as pd

from guided_rl.cli import main


def test_demo_trains_guided_and_partial_and_says_what_happened(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--steps", "4000", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "p_full (guided)" in text and "test (deterministic)" in text and "8.574" in text
    guided = pd.read_csv(out / "guided" / "progress.csv")
    partial = pd.read_csv(out / "partial" / "progress.csv")
    assert guided["p_full"].iloc[0] == 1 and guided["p_full"].iloc[-1] == 0
    assert (partial["p_full"] == 0).all()
    for regime in ("guided", "partial"):
        assert (out / regime / "summary.json").exists()
        assert len(pd.read_csv(out / regime / "eval.csv")) >= 2
