"""Schedules for ``p_full``, the share of full-state samples (docs/guidance.md, "Schedules").

A schedule maps a counter ``k`` (on-policy: the iteration index, off-policy: the environment
step) to ``p_full(k)`` in [0, 1]. Every schedule starts at 1. Schedules are small picklable
classes, so they can be saved with a model and printed in a run's config.
"""

from __future__ import annotations

import math
from typing import Any


class Schedule:
    """Base class: ``schedule(k) -> p_full``."""

    def __call__(self, k: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The schedule as plain data (``make_schedule(**d)`` rebuilds it)."""
        return {"name": self.name, **self._params()}

    name = "base"

    def _params(self) -> dict[str, Any]:  # pragma: no cover - abstract
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self._params().items())
        return f"{type(self).__name__}({args})"

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self._params() == other._params()  # type: ignore[attr-defined]


def _check_end(end: float) -> float:
    if not math.isfinite(end) or end <= 0:
        raise ValueError(f"schedule end must be a positive number of iterations/steps, got {end}")
    return float(end)


class LinearSchedule(Schedule):
    """The thesis's schedule: ``p_full(k) = max(0, 1 - decay * k)``.

    Args:
        decay: the thesis's ``d``, the drop of ``p_full`` per iteration (on-policy) or per step
            (off-policy); must be >= 0 (0 keeps ``p_full = 1``).

    ``LinearSchedule.until(end)`` reaches 0 at ``k = end`` (the thesis: half the run).
    """

    name = "linear"

    def __init__(self, decay: float):
        if not math.isfinite(decay) or decay < 0:
            raise ValueError(f"linear schedule rate (decay) must be >= 0, got {decay}")
        self.decay = float(decay)

    @classmethod
    def until(cls, end: float) -> LinearSchedule:
        """The linear schedule that reaches 0 at ``k = end``."""
        return cls(1.0 / _check_end(end))

    def __call__(self, k: float) -> float:
        return max(0.0, 1.0 - self.decay * k)

    def _params(self) -> dict[str, Any]:
        return {"decay": self.decay}


class ExponentialSchedule(Schedule):
    """``p_full(k) = exp(-rate * k)``, cut to 0 from ``k = end`` on (if given).

    Args:
        rate: decay rate per iteration/step, >= 0.
        end: optional point from which ``p_full`` is 0 (so training finishes on partial
            samples only, as with the linear schedule).
    """

    name = "exponential"

    def __init__(self, rate: float, end: float | None = None):
        if not math.isfinite(rate) or rate < 0:
            raise ValueError(f"exponential schedule rate must be >= 0, got {rate}")
        self.rate = float(rate)
        self.end = None if end is None else _check_end(end)

    @classmethod
    def until(cls, end: float, final: float = 0.01) -> ExponentialSchedule:
        """Falls to ``final`` just before ``k = end`` and to 0 at ``end``."""
        if not 0 < final < 1:
            raise ValueError(f"exponential schedule final value must lie in (0, 1), got {final}")
        end = _check_end(end)
        return cls(-math.log(final) / end, end)

    def __call__(self, k: float) -> float:
        if self.end is not None and k >= self.end:
            return 0.0
        return math.exp(-self.rate * k)

    def _params(self) -> dict[str, Any]:
        return {"rate": self.rate, "end": self.end}


class CosineSchedule(Schedule):
    """``p_full(k) = (1 + cos(pi * k / end)) / 2`` until ``end``, then 0.

    Starts flat (long full-state phase), falls fastest at ``end / 2``.
    """

    name = "cosine"

    def __init__(self, end: float):
        self.end = _check_end(end)

    @classmethod
    def until(cls, end: float) -> CosineSchedule:
        return cls(end)

    def __call__(self, k: float) -> float:
        if k >= self.end:
            return 0.0
        return 0.5 * (1.0 + math.cos(math.pi * max(k, 0.0) / self.end))

    def _params(self) -> dict[str, Any]:
        return {"end": self.end}


class ConstantSchedule(Schedule):
    """``p_full(k) = value`` (1 for the ``full`` regime, 0 for ``partial``)."""

    name = "constant"

    def __init__(self, value: float):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"constant p_full must lie in [0, 1], got {value}")
        self.value = float(value)

    def __call__(self, k: float) -> float:
        return self.value

    def _params(self) -> dict[str, Any]:
        return {"value": self.value}


SCHEDULES: dict[str, type[Schedule]] = {
    cls.name: cls for cls in (LinearSchedule, ExponentialSchedule, CosineSchedule, ConstantSchedule)
}


def make_schedule(name: str, end: float | None = None, **params: Any) -> Schedule:
    """Build a schedule by name.

    With only ``end`` given, the shape reaches 0 at ``end`` (``LinearSchedule.until(end)`` and
    so on); otherwise ``params`` go to the constructor (e.g. ``decay=0.002``).
    """
    if name not in SCHEDULES:
        raise ValueError(f"unknown schedule {name!r}; expected one of {sorted(SCHEDULES)}")
    cls = SCHEDULES[name]
    if params:
        if end is not None:
            params["end"] = end
        return cls(**params)
    if end is None:
        raise ValueError(f"schedule {name!r} needs an end point or explicit parameters")
    return cls.until(end)  # type: ignore[attr-defined]
