"""guided_rl.wrappers."""
