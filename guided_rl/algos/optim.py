"""Optimiser settings the fast classes share."""

from __future__ import annotations

from typing import Any


def with_foreach_adam(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """SB3's Adam for an actor-critic policy (ε 1e-5) stepping all parameters in one call: on
    the CPU the same arithmetic tensor by tensor, bit for bit, without the Python loop over
    parameters. ``policy_kwargs`` naming an optimizer or its keywords keep theirs."""
    kwargs = dict(policy_kwargs)
    if "optimizer_class" not in kwargs:
        kwargs.setdefault("optimizer_kwargs", {"eps": 1e-5, "foreach": True})
    return kwargs
