"""Partial-view wrappers: turn any fully observable Gymnasium env into a guided_rl task.

Every wrapper here follows the one convention of the library (README, "Tasks" and "Your own
task"; ``docs/guidance.md``, "Views and frames"):

* ``reset``/``step`` return the **partial view** (what the agent has at test time);
* ``info["full_obs"]`` holds the **full view of the same step**, i.e. the inner env's observation,
  untouched, with the same shape and dtype as the partial view.

Three ways to describe the partial view:

* :class:`MaskedObservation` -- hide dims by index (set to a fill value, 0 by default);
* :class:`FunctionObservation` -- any function ``fn(full_obs) -> partial_obs``;
* :class:`NoisyObservation` -- add Gaussian noise, drawn once per step from the wrapper's own
  generator (seeded from the reset seed, never the inner env's generator).

Example::

    >>> import gymnasium as gym
    >>> from guided_rl.wrappers.partial import MaskedObservation
    >>> env = MaskedObservation(gym.make("Hopper-v5"), hidden=[(2, 6)])
    >>> obs, info = env.reset(seed=0)
    >>> bool((obs[2:7] == 0).all()), info["full_obs"].shape
    (True, (11,))
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = [
    "FunctionObservation",
    "MaskedObservation",
    "NoisyObservation",
    "PartialObservation",
    "derived_generator",
    "noise_generator",
    "parse_hidden",
]

# Spawn key that separates a task's noise stream from the base env's own stream. Gymnasium seeds
# ``np_random`` as PCG64(SeedSequence(seed)); seeding the noise with the bare seed would replay
# the very bits the base env uses for its own randomness.
_NOISE_SPAWN_KEY = (0x6E6F697365,)  # "noise"


def noise_generator(seed: int | None) -> np.random.Generator:
    """Return the generator a task uses for the randomness it adds (sensor noise).

    It is derived from the reset ``seed`` but independent of the base env's ``np_random``
    (same seed, different spawn key), so adding noise never changes the base trajectory and
    the noise stream is not a replay of the base env's random numbers.

    Args:
        seed: the seed passed to ``reset``; ``None`` draws fresh OS entropy.
    """
    return derived_generator(seed, _NOISE_SPAWN_KEY)


def derived_generator(seed: int | None, spawn_key: tuple[int, ...]) -> np.random.Generator:
    """A generator seeded from ``seed`` under its own ``spawn_key``: reproducible from the reset
    seed, and not the stream Gymnasium gives the base env (``SeedSequence(seed)``)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=spawn_key)))


def _require_1d_box(space: gym.Space, who: str) -> spaces.Box:
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise ValueError(f"{who} needs a 1-D Box observation space, got {space}")
    return space


def _is_int(value: Any) -> bool:
    # bool is an int subclass, but True as an index is almost surely a mistake.
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def parse_hidden(hidden: int | Iterable[int | tuple[int, int]], size: int) -> tuple[int, ...]:
    """Validate a description of hidden dims against an observation of ``size`` dims.

    Args:
        hidden: an int, or an iterable whose items are ints (one dim) or ``(start, stop)`` pairs
            (an **inclusive** range of dims, as in the mask table of ``guided_rl.envs.mujoco``:
            ``(2, 6)`` is 2, 3, 4, 5, 6).
        size: the size of the (1-D) observation the indices refer to.

    Returns:
        The sorted tuple of distinct hidden indices.

    Raises:
        ValueError: on an empty description, a non-int index, a negative index, an index
            ``>= size``, or a range with ``start > stop``; the message names the bad item.
    """
    items = [hidden] if _is_int(hidden) else list(hidden)  # type: ignore[arg-type]
    if not items:
        raise ValueError("hidden must name at least one observation index, got an empty mask")
    out: set[int] = set()
    for item in items:
        if _is_int(item):
            start = stop = int(item)  # type: ignore[arg-type]
        elif isinstance(item, (tuple, list)) and len(item) == 2 and all(_is_int(v) for v in item):
            start, stop = int(item[0]), int(item[1])
            if start > stop:
                raise ValueError(
                    f"hidden range {tuple(item)} has start > stop (ranges are inclusive)"
                )
        else:
            raise ValueError(
                f"hidden index {item!r} is not an int or an inclusive (start, stop) pair of ints"
            )
        for index in (start, stop):
            if index < 0:
                raise ValueError(
                    f"hidden index {index} is negative; use indices 0..{size - 1} "
                    f"for an observation of size {size}"
                )
            if index >= size:
                raise ValueError(
                    f"hidden index {index} is out of range for an observation of size {size} "
                    f"(valid indices: 0..{size - 1})"
                )
        out.update(range(start, stop + 1))
    return tuple(sorted(out))


class PartialObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Base class: emit a partial view and put the inner env's observation in ``info["full_obs"]``.

    Subclasses only implement :meth:`observation` (full view -> partial view) and, if they add
    randomness, :meth:`_on_reset`. ``observation`` is called exactly once per ``reset``/``step``,
    so a random partial view is drawn once per step and every consumer sees the same numbers.

    The inner env's ``observation_space`` is never modified; a subclass that changes the bounds
    sets ``self.observation_space`` to a new space. ``info["full_obs"]`` always lies in the inner
    env's space, the returned observation in this wrapper's space.

    Attributes:
        hidden_indices: the dims the partial view hides (tuple of ints), or ``None`` when the
            partial view is not a mask (a function, noise).
    """

    hidden_indices: tuple[int, ...] | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the inner env; return ``(partial view, info)`` with ``info["full_obs"]``."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._on_reset(seed)
        info["full_obs"] = obs
        return self.observation(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the inner env; return its transition with the partial view as observation."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["full_obs"] = obs
        return self.observation(obs), reward, terminated, truncated, info

    def _on_reset(self, seed: int | None) -> None:
        """Hook for subclasses with their own randomness (called after the inner reset)."""

    def observation(self, observation: Any) -> Any:  # pragma: no cover - abstract
        """Map the full view to the partial view (must return a new array)."""
        raise NotImplementedError


class MaskedObservation(PartialObservation):
    """Hide observation dims by index: the partial view has ``fill`` there, the rest unchanged.

    Args:
        env: the fully observable env (1-D Box observations).
        hidden: the hidden dims: an int, or ints and inclusive ``(start, stop)`` pairs, e.g.
            ``[(2, 6)]`` or ``[0, 3, (5, 7)]``. Validated against the observation size.
        fill: the value hidden dims take (default 0.0, as in the thesis).

    Attributes:
        hidden_indices: the sorted tuple of hidden dims.

    Raises:
        ValueError: on an empty mask, a negative or non-int index, or an index outside the
            observation (the message names the index and the observation size).
    """

    def __init__(
        self,
        env: gym.Env,
        hidden: int | Iterable[int | tuple[int, int]],
        fill: float = 0.0,
    ):
        gym.utils.RecordConstructorArgs.__init__(self, hidden=hidden, fill=fill)
        gym.ObservationWrapper.__init__(self, env)
        box = _require_1d_box(env.observation_space, "MaskedObservation")
        self.hidden_indices = parse_hidden(hidden, box.shape[0])
        self.fill = float(fill)
        self._hidden = np.asarray(self.hidden_indices, dtype=np.intp)
        # The fill value may lie outside a hidden dim's bounds (e.g. a dim bounded to [1, 2]):
        # widen just those bounds so the partial view stays inside this wrapper's space.
        low, high = box.low.copy(), box.high.copy()
        low[self._hidden] = np.minimum(low[self._hidden], self.fill)
        high[self._hidden] = np.maximum(high[self._hidden], self.fill)
        self.observation_space = spaces.Box(low, high, shape=box.shape, dtype=box.dtype)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Return a copy of ``observation`` with the hidden dims set to ``fill``."""
        partial = observation.copy()
        partial[self._hidden] = self.fill
        return partial


class FunctionObservation(PartialObservation):
    """Partial view computed by a user function of the full view.

    Args:
        env: the fully observable env.
        fn: ``fn(full_obs) -> partial_obs``; must return an array of the full view's shape and
            dtype (checked every step, cheaply) and must not modify its input in place.
        observation_space: the space of the partial view; defaults to the inner env's space
            (pass a wider one if ``fn`` can leave it).

    Note:
        A lambda or closure ``fn`` cannot be serialised, so ``env.spec.to_json()`` fails for a
        stack holding this wrapper; use a module-level function when the spec must be stored.

    Raises:
        TypeError: if ``fn`` is not callable.
        ValueError: when ``fn`` returns something of another shape or dtype than the full view.
    """

    def __init__(
        self,
        env: gym.Env,
        fn: Callable[[Any], Any],
        observation_space: gym.Space | None = None,
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self, fn=fn, observation_space=observation_space, _disable_deepcopy=True
        )
        gym.ObservationWrapper.__init__(self, env)
        if not callable(fn):
            raise TypeError(f"fn must be callable (full_obs -> partial_obs), got {fn!r}")
        self.fn = fn
        if observation_space is not None:
            self.observation_space = observation_space
        inner = env.observation_space
        self._shape = getattr(inner, "shape", None)
        self._dtype = getattr(inner, "dtype", None)

    def observation(self, observation: Any) -> Any:
        """Return ``fn(observation)`` after checking its shape and dtype."""
        partial = self.fn(observation)
        if partial is observation:
            raise ValueError(
                "fn returned its input object; return a new array so that info['full_obs'] "
                "keeps the full view"
            )
        shape, dtype = getattr(partial, "shape", None), getattr(partial, "dtype", None)
        if shape != observation.shape or dtype != observation.dtype:
            raise ValueError(
                f"fn must return the full view's shape and dtype {observation.shape} "
                f"{observation.dtype}, got {shape} {dtype} ({type(partial).__name__})"
            )
        return partial


class NoisyObservation(PartialObservation):
    """Partial view = full view + Gaussian noise N(0, sigma^2) on every dim.

    The noise is drawn once per step (also at reset) from the wrapper's own generator, seeded
    from the reset seed (see :func:`noise_generator`): the same seed gives the same noise, and
    the inner env's trajectory (``info["full_obs"]``, rewards, termination) is exactly the one
    it has without the wrapper. A reset without a seed continues the current noise stream.

    Args:
        env: the fully observable env (floating-point Box observations).
        sigma: the noise standard deviation, a float or an array broadcastable to the
            observation shape; every entry finite and ``>= 0``.
        widen_bounds: ``True`` (default) widens the observation space by 20 sigma on each side
            (unbounded dims stay unbounded) so noisy views stay inside it; ``False`` keeps the
            inner space and clips the noisy view into it (a saturating sensor; note that clipping
            biases the noise at the bounds).

    Raises:
        ValueError: on a negative or non-finite sigma, or a sigma that does not broadcast.
    """

    def __init__(self, env: gym.Env, sigma: float | np.ndarray = 0.05, widen_bounds: bool = True):
        gym.utils.RecordConstructorArgs.__init__(self, sigma=sigma, widen_bounds=widen_bounds)
        gym.ObservationWrapper.__init__(self, env)
        box = env.observation_space
        if not isinstance(box, spaces.Box) or not np.issubdtype(box.dtype, np.floating):
            raise ValueError(
                f"NoisyObservation needs a floating-point Box observation space, got {box}"
            )
        sig = np.asarray(sigma, dtype=np.float64)
        if not np.all(np.isfinite(sig)) or np.any(sig < 0):
            raise ValueError(f"sigma must be finite and >= 0 (a standard deviation), got {sigma!r}")
        try:
            np.broadcast_to(sig, box.shape)
        except ValueError:
            raise ValueError(
                f"sigma of shape {sig.shape} does not broadcast to the observation shape {box.shape}"
            ) from None
        self.sigma = sig.astype(box.dtype)  # same dtype as the view: no upcast per step
        self.widen_bounds = bool(widen_bounds)
        if self.widen_bounds:
            margin = 20.0 * np.broadcast_to(sig, box.shape)
            low = (box.low.astype(np.float64) - margin).astype(box.dtype)
            high = (box.high.astype(np.float64) + margin).astype(box.dtype)
            self.observation_space = spaces.Box(low, high, shape=box.shape, dtype=box.dtype)
            self._clip: tuple[np.ndarray, np.ndarray] | None = None
        else:
            self._clip = (box.low, box.high)
        self._rng: np.random.Generator | None = None

    def _on_reset(self, seed: int | None) -> None:
        if seed is not None or self._rng is None:
            self._rng = noise_generator(seed)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Return ``observation + noise`` (noise drawn now, once)."""
        if self._rng is None:  # observation() used before any reset
            self._rng = noise_generator(None)
        noise = self._rng.standard_normal(observation.shape, dtype=observation.dtype)
        noise *= self.sigma
        noise += observation
        if self._clip is not None:
            np.clip(noise, self._clip[0], self._clip[1], out=noise)
        return noise
