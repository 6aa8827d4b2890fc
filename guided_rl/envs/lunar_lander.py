"""LunarLander-POMDP (a blind band) and Noisy-LunarLander (sensor noise), on LunarLander-v3."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.box2d.lunar_lander import FPS, LEG_DOWN, SCALE, VIEWPORT_H, LunarLander

from guided_rl.wrappers.partial import noise_generator

__all__ = ["LunarLanderPOMDP", "NoisyLunarLander", "band_to_obs_y"]

# World height of the viewport and the world y the observation's y is measured from:
# LunarLander-v3 reports obs[1] = (pos.y - (helipad_y + LEG_DOWN / SCALE)) / (H / 2) with the
# helipad at H / 4 (gymnasium/envs/box2d/lunar_lander.py, reset() and step()).
_H = VIEWPORT_H / SCALE
_OBS_Y_ORIGIN = _H / 4 + LEG_DOWN / SCALE
_OBS_Y_SCALE = _H / 2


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
        partial, info = self._views(obs)
        base_info.update(info)
        return partial, reward, terminated, truncated, base_info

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
        **kwargs: Any,
    ):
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
        #: observation-y limits of the band (open interval).
        self.blind_y_range = (band_to_obs_y(low_frac), band_to_obs_y(high_frac))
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
        return self._views(obs)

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
