"""guided_rl.algos."""
