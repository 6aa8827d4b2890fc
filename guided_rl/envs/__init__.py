"""Tasks of the thesis (placeholder; the envs work replaces this)."""

TASK_IDS: tuple[str, ...] = ()


def register_envs() -> None:
    """Register every guided_rl task with Gymnasium (idempotent)."""
