"""One cache for the running observation filters of COPOS and the baselines-style TRPO/PPO."""

from __future__ import annotations

from collections.abc import Callable

import torch as th
from torch import nn


def cached_by_version(
    owner: nn.Module,
    slot: str,
    buffers: tuple[th.Tensor, ...],
    compute: Callable[[], tuple[th.Tensor, ...]],
) -> tuple[th.Tensor, ...]:
    """``compute()``, recomputed only when one of ``buffers`` changed since the last call.

    The rollout calls a filter once per step with statistics that change once per iteration:
    the buffers' in-place version counters (bumped by ``+=`` updates and ``load_state_dict``)
    and identities key the cache, kept in ``owner.__dict__[slot]`` (outside the module's
    state). An ``owner._apply`` that replaces the buffers should reset the slot to ``None``.
    """
    key = tuple((id(b), b._version) for b in buffers)
    cache = owner.__dict__.get(slot)
    if cache is None or cache[0] != key:
        with th.no_grad():
            cache = (key, *compute())
        owner.__dict__[slot] = cache
    return cache[1:]
