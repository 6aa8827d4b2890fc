"""guided_rl.experiments."""
