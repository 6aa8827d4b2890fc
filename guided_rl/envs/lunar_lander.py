"""LunarLander-POMDP (a blind band) and Noisy-LunarLander (sensor noise), on LunarLander-v3."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.box2d.lunar_lander import (
    FPS,
    LEG_DOWN,
    SCALE,
    VIEWPORT_H,
    VIEWPORT_W,
    LunarLander,
)

from guided_rl.wrappers.partial import noise_generator

__all__ = ["LunarLanderPOMDP", "NoisyLunarLander", "band_to_obs_y"]

# World height of the viewport and the world y the observation's y is measured from:
# LunarLander-v3 reports obs[1] = (pos.y - (helipad_y + LEG_DOWN / SCALE)) / (H / 2) with the
# helipad at H / 4 (gymnasium/envs/box2d/lunar_lander.py, reset() and step()).
_H = VIEWPORT_H / SCALE
_OBS_Y_ORIGIN = _H / 4 + LEG_DOWN / SCALE
_OBS_Y_SCALE = _H / 2


#: ``y_scale="original"``: the original LunarLander-POMDP (and gym's LunarLander-v2 before
#: 2018-08) divided y by W/2 instead of H/2, so its y is 2/3 of ours (start 0.94 instead of 1.41)
#: and its reward shaping, -100·sqrt(x² + y²) + ..., weighs height less.
ORIGINAL_Y_FACTOR = VIEWPORT_H / VIEWPORT_W


def _shaping(obs: np.ndarray) -> float:
    """LunarLander's potential: -100·|(x, y)| - 100·|(vx, vy)| - 100·|angle| + 10·legs."""
    return (
        -100.0 * math.hypot(float(obs[0]), float(obs[1]))
        - 100.0 * math.hypot(float(obs[2]), float(obs[3]))
        - 100.0 * abs(float(obs[4]))
        + 10.0 * float(obs[6])
        + 10.0 * float(obs[7])
    )


def band_to_obs_y(fraction: float) -> float:
    """Observation y (``obs[1]``) of the world height ``fraction * H`` (H = 400 / 30).

    ``band_to_obs_y(0.5) = 0.41`` and ``band_to_obs_y(0.75) = 0.91``; the lander starts at
    ``band_to_obs_y(1.0) = 1.41``.
    """
    return (fraction * _H - _OBS_Y_ORIGIN) / _OBS_Y_SCALE


class _LunarLanderTask(gym.Env):
    """Shared plumbing: owns a bare ``LunarLander`` and forwards actions, seeds and rendering.

    The base env is built without its own TimeLimit; the registered id adds the 1000-step one,
    so the time limit is applied once, as for ``LunarLander-v3``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": FPS}
    hidden_indices: tuple[int, ...] | None = None

    def __init__(self, render_mode: str | None = None, continuous: bool = True, **kwargs: Any):
        #: the underlying Gymnasium LunarLander (the full state lives there).
        self.base = LunarLander(render_mode=render_mode, continuous=continuous, **kwargs)
        self.render_mode = render_mode
        self.action_space = self.base.action_space

    @property
    def continuous(self) -> bool:
        """Whether the base env has continuous actions (read by gymnasium's ``heuristic``)."""
        return self.base.continuous

    def _base_reset(self, seed: int | None, options: dict[str, Any] | None) -> np.ndarray:
        # Our own np_random is seeded too (the env checker expects it); the base env keeps its
        # own generator, so its trajectory is exactly LunarLander-v3's under the same seed.
        super().reset(seed=seed)
        obs, _ = self.base.reset(seed=seed, options=options)
        return obs

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the base env; reward and termination are the base env's, the views are the
        task's (``_views``, which draws Noisy-LunarLander's noise for this step)."""
        obs, reward, terminated, truncated, base_info = self.base.step(action)
        obs, reward = self._rescale(obs, float(reward), terminated)
        partial, info = self._views(obs)
        base_info.update(info)
        return partial, reward, terminated, truncated, base_info

    def _rescale(
        self, obs: np.ndarray, reward: float, terminated: bool
    ) -> tuple[np.ndarray, float]:
        """Hook for another observation scale (and the reward shaping that follows from it)."""
        return obs, reward

    def render(self) -> np.ndarray | None:
        """Render the base env (``rgb_array``: an (400, 600, 3) uint8 frame)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self.base.render()

    def close(self) -> None:
        """Close the base env (its pygame window, if any)."""
        self.base.close()


class LunarLanderPOMDP(_LunarLanderTask):
    """LunarLander with a blind band between the start and the pad.

    ## Description
    ``LunarLander-v3`` (``continuous=True``, no wind), after Zhi's LunarLander-POMDP as used in
    the thesis (section 4.1.1). While the lander body is inside a horizontal band of the sky
    (world y strictly between ``0.5 H`` and ``0.75 H`` by default, H = 400/30, full width) it
    perceives nothing but an alarm. Inside/outside is decided on the observation's y:
    ``y_low < obs[1] < y_high`` with ``y_low, y_high = band_to_obs_y(blind_band)`` (0.41, 0.91
    by default; same as the world-y rule up to float32 rounding), exposed as
    :attr:`blind_y_range`.

    ## Action Space
    The base env's: ``Box(-1, 1, (2,), float32)`` (main engine, side engines).

    ## Observation Space
    ``Box`` of 9 float32 dims: the base's 8 (x, y, vx, vy, angle, angular velocity, left and
    right leg contact) and the alarm ``b`` (dim 8): -1 inside the band, +1 outside.

    - Full view (``info["full_obs"]``): base observation + alarm.
    - Partial view (observation): the full view outside the band; inside it dims 0-7 are 0
      (``blind_fill="zeros"``) or repeat the last out-of-band reading (``blind_fill="hold"``,
      what the original code did; zeros while no such reading exists), and ``b = -1``.

    ``info["blind"]`` (bool) and :attr:`is_blind` tell whether the current step is in the band.

    ## Rewards
    The base env's, from the true state, identical under the same seed and actions.

    ## Starting State
    The base env's: the lander at the top (obs y = 1.41), above the band; the pad below it.

    ## Episode Termination
    The base env's (crash, leaving the screen, coming to rest); truncated at 1000 steps.

    ## Arguments
    - ``blind_band`` ((float, float), (0.5, 0.75)): band limits as fractions of H.
    - ``blind_fill`` ("zeros" | "hold"): what the partial view shows inside the band.
    - ``y_scale`` ("v3" | "original"): ``original`` reports y divided by W/2, as the original
      code (on gym's LunarLander-v2 of early 2018) did: y and the band limits are 2/3 of ours and
      the reward's shaping term uses that y (a terminal ±100 stays as it is).
    - ``render_mode`` (None | "human" | "rgb_array"): ``rgb_array`` frames show the band as a
      translucent grey row (``human`` shows the base window without it).
    - Any other keyword (``gravity``, ``enable_wind``, ..., ``continuous``) goes to
      ``LunarLander``.

    ## Version History
    - v0: initial version on LunarLander-v3.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        blind_band: tuple[float, float] = (0.5, 0.75),
        blind_fill: str = "zeros",
        y_scale: str = "v3",
        **kwargs: Any,
    ):
        if y_scale not in ("v3", "original"):
            raise ValueError(f"y_scale must be 'v3' or 'original', got {y_scale!r}")
        try:
            low_frac, high_frac = (float(v) for v in blind_band)
        except (TypeError, ValueError):
            raise ValueError(
                f"blind_band must be two fractions of H (low, high), got {blind_band!r}"
            ) from None
        if not (math.isfinite(low_frac) and math.isfinite(high_frac) and low_frac < high_frac):
            raise ValueError(f"blind_band must be finite with low < high, got {blind_band!r}")
        if blind_fill not in ("zeros", "hold"):
            raise ValueError(f"blind_fill must be 'zeros' or 'hold', got {blind_fill!r}")
        super().__init__(render_mode=render_mode, **kwargs)
        self.blind_band = (low_frac, high_frac)
        self.blind_fill = blind_fill
        self.y_scale = y_scale
        factor = ORIGINAL_Y_FACTOR if y_scale == "original" else 1.0
        #: observation-y limits of the band (open interval), in the observation's scale.
        self.blind_y_range = (factor * band_to_obs_y(low_frac), factor * band_to_obs_y(high_frac))
        self._shaping_pair: tuple[float, float] | None = None  # (v3, original) of the last state
        base_space = self.base.observation_space
        self.observation_space = spaces.Box(
            np.append(base_space.low, -1.0).astype(np.float32),
            np.append(base_space.high, 1.0).astype(np.float32),
            dtype=np.float32,
        )
        self.is_blind = False
        self._held: np.ndarray | None = None

    def _views(self, obs: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        low, high = self.blind_y_range
        blind = low < float(obs[1]) < high
        full = np.empty(9, dtype=np.float32)
        full[:8] = obs
        full[8] = -1.0 if blind else 1.0
        if blind:
            partial = np.zeros(9, dtype=np.float32)
            partial[8] = -1.0
            if self._held is not None:  # only ever set in "hold" mode
                partial[:8] = self._held
        else:
            partial = full.copy()
            if self.blind_fill == "hold":
                self._held = obs  # the base returns a fresh array each step: no copy needed
        self.is_blind = blind
        return partial, {"full_obs": full, "blind": blind}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the base env; return the partial view, with the full view in ``info``."""
        obs = self._base_reset(seed, options)
        self._held = None
        self._shaping_pair = None
        obs, _ = self._rescale(obs, 0.0, False)
        return self._views(obs)

    def _rescale(
        self, obs: np.ndarray, reward: float, terminated: bool
    ) -> tuple[np.ndarray, float]:
        if self.y_scale == "v3":
            return obs, reward
        scaled = obs.copy()
        scaled[1] = obs[1] * np.float32(ORIGINAL_Y_FACTOR)
        pair = (_shaping(obs), _shaping(scaled))
        if self._shaping_pair is not None and not terminated:
            # the base paid shaping_v3 - previous; the original pays the same in its own y
            reward += (pair[1] - self._shaping_pair[1]) - (pair[0] - self._shaping_pair[0])
        self._shaping_pair = pair
        return scaled, reward

    def render(self) -> np.ndarray | None:
        """Base frame with the blind band drawn as a translucent grey row (``rgb_array``)."""
        frame = super().render()
        if self.render_mode == "rgb_array" and frame is not None:
            # Frame row 0 is the top of the screen; world height f * H is pixel row (1 - f) * VH.
            top = round(VIEWPORT_H * (1.0 - self.blind_band[1]))
            bottom = round(VIEWPORT_H * (1.0 - self.blind_band[0]))
            top, bottom = max(0, top), min(frame.shape[0], bottom)
            if top < bottom:
                band = frame[top:bottom].astype(np.uint16)
                frame[top:bottom] = ((band + 128) // 2).astype(np.uint8)  # 50% grey overlay
        return frame


class NoisyLunarLander(_LunarLanderTask):
    """LunarLander whose every observation carries Gaussian sensor noise.

    ## Description
    ``LunarLander-v3`` (``continuous=True``, no wind) observed through a noisy sensor (thesis
    section 4.1.1, Noisy-LunarLander): the partial view is the full view plus N(0, sigma^2) on
    every dim. The noise is drawn once per step (also at reset) from the task's own generator,
    seeded from the reset seed (independent of the base env's generator): the same seed gives
    the same noise, and the base trajectory is exactly LunarLander-v3's.

    ## Action Space
    The base env's: ``Box(-1, 1, (2,), float32)``.

    ## Observation Space
    8 float32 dims, no alarm. Full view (``info["full_obs"]``): the base observation. Partial
    view (observation): full view + noise. The space is the base's widened by ``20 sigma`` on
    each side (leg contacts are 0 at reset, so noise leaves the base's [0, 1]). Nothing is
    hidden (``hidden_indices`` is ``None``).

    ## Rewards
    The base env's, from the true state.

    ## Starting State
    The base env's.

    ## Episode Termination
    The base env's; truncated at 1000 steps.

    ## Arguments
    - ``sigma`` (float, 0.05): the noise standard deviation (>= 0).
    - ``render_mode`` (None | "human" | "rgb_array"): the base env's rendering.
    - Any other keyword goes to ``LunarLander``.

    ## Version History
    - v0: initial version on LunarLander-v3.
    """

    def __init__(self, render_mode: str | None = None, sigma: float = 0.05, **kwargs: Any):
        sigma = float(sigma)
        if not (math.isfinite(sigma) and sigma >= 0.0):
            raise ValueError(f"sigma must be finite and >= 0 (a standard deviation), got {sigma!r}")
        super().__init__(render_mode=render_mode, **kwargs)
        self.sigma = sigma
        base_space = self.base.observation_space
        margin = 20.0 * sigma
        self.observation_space = spaces.Box(
            (base_space.low.astype(np.float64) - margin).astype(np.float32),
            (base_space.high.astype(np.float64) + margin).astype(np.float32),
            dtype=np.float32,
        )
        self._sigma32 = np.float32(sigma)
        self._rng: np.random.Generator | None = None

    def _views(self, obs: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        assert self._rng is not None
        partial = self._rng.standard_normal(8, dtype=np.float32)
        partial *= self._sigma32
        partial += obs
        return partial, {"full_obs": obs}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the base env (and the noise stream when a seed is given)."""
        obs = self._base_reset(seed, options)
        if seed is not None or self._rng is None:
            self._rng = noise_generator(seed)
        return self._views(obs)
