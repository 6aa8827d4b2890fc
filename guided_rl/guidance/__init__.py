"""guided_rl.guidance."""
