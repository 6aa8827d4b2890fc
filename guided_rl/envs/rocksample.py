"""RockSample(n, k) with a full view (true rock values) and a partial view (rock values hidden)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["CLASSIC_LAYOUTS", "EAST", "NORTH", "SAMPLE", "SOUTH", "WEST", "RockSampleEnv"]

NORTH, EAST, SOUTH, WEST, SAMPLE = 0, 1, 2, 3, 4
"""Action indices; ``5 + i`` checks rock ``i``."""

# Classic layouts of the literature (Smith & Simmons 2004): (start, rocks). The thesis's own
# layouts are not recoverable: gym-pomdp, which it ran, never had a (4,4) or (5,7) layout, so
# its authors added theirs; its exit values only fix the start column, x = 0 (docs/results.md).
CLASSIC_LAYOUTS: dict[tuple[int, int], tuple[tuple[int, int], tuple[tuple[int, int], ...]]] = {
    (4, 4): ((0, 2), ((3, 1), (2, 1), (1, 3), (1, 0))),
    (5, 7): ((0, 2), ((1, 0), (2, 1), (1, 2), (2, 2), (4, 2), (0, 3), (3, 4))),
}

# Rock value encoding of the full view and sensor readings of both views (see the class
# docstring, "Observation Space").
_GOOD, _BAD, _SAMPLED = 2.0, 1.0, 0.0
_READ_NONE, _READ_BAD, _READ_GOOD = 0.0, 1.0, 2.0

# Distance at which the sensor efficiency eta = 2^(-d / 20) halves (gym-pomdp's value).
_HALF_EFFICIENCY_DISTANCE = 20.0

_EXIT_REWARD = 10.0
_GOOD_REWARD = 10.0
_BAD_REWARD = -10.0
_PENALTY = -100.0


def _as_cell(value: Any, what: str, n: int) -> tuple[int, int]:
    try:
        x, y = value
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be an (x, y) pair of ints, got {value!r}") from None
    if not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (x, y)):
        raise ValueError(f"{what} must be an (x, y) pair of ints, got {value!r}")
    if not (0 <= x < n and 0 <= y < n):
        raise ValueError(f"{what} {(int(x), int(y))} lies outside the {n}x{n} grid (0..{n - 1})")
    return int(x), int(y)


class RockSampleEnv(gym.Env):
    """RockSample(n, k): a rover on an n x n grid samples rocks of unknown quality.

    ## Description
    The POMDP of Smith & Simmons (2004) with the semantics of gym-pomdp (d3sm0/gym_pomdp), the
    implementation the thesis used. The rover knows its position and the rock positions, not
    whether each rock is good or bad; a noisy long-range sensor tells, more reliably the closer
    the rover is. Grid coordinates: x to the right, y up, both in ``0..n-1``.

    ## Action Space
    ``Discrete(5 + k)``: 0 North (y+1), 1 East (x+1), 2 South (y-1), 3 West (x-1), 4 Sample,
    ``5 + i`` Check rock ``i``.

    ## Observation Space
    ``Box(0, 2, (k + 2n + 1,), float32)``, laid out as

    | slice | size | full view (``info["full_obs"]``) | partial view (observation) |
    |---|---|---|---|
    | ``[0, k)`` rock values | k | 2 good, 1 bad, 0 sampled | **0 (hidden)** |
    | ``[k, k+n)`` x one-hot | n | rover x | same |
    | ``[k+n, k+2n)`` y one-hot | n | rover y | same |
    | ``k+2n`` sensor reading | 1 | 0 none, 1 bad, 2 good | same |

    The reading is 0 after every action but a check. A check of rock ``i`` at distance ``d`` is
    correct with probability ``(1 + 2^(-d/20)) / 2``; a sampled rock reads like a bad rock.
    A history wrapper inserts the previous action at index :attr:`history_action_position`
    (``k + 2n``, just before the reading), giving the thesis's frame order
    flag, rock values, x, y, previous action, reading (table 4.3).

    ## Rewards
    Exit (East from ``x = n-1``): +10. Sample on an unsampled rock: +10 good, -10 bad.
    Sample on an empty cell or a sampled rock: -100. Bump (North/South/West off the grid):
    -100, position unchanged. Moves and checks: 0. The reported return is discounted with
    gamma 0.95 (leaving East at once scores ``10 * 0.95^(n-1)``).

    ## Starting State
    The rover at ``start``; every rock good or bad with probability 0.5, drawn at each reset
    from the env's ``np_random``; reading 0.

    ## Episode Termination
    Terminated on the exit, a bump, or a sample of an empty cell or a sampled rock. Truncated
    after 100 steps by the registered ``TimeLimit``. The terminal observation shows the rover
    on its last cell (after an exit there is no cell to one-hot encode).

    ## Arguments
    - ``n`` (int, 4): grid size; ``k`` (int, 4): number of rocks.
    - ``rock_positions``: ``k`` distinct ``(x, y)`` cells inside the grid. Default: the classic
      layout for (4, 4) and (5, 7); for other ``(n, k)`` a fixed layout drawn from
      ``layout_seed`` (the same for every episode and every process).
    - ``start`` ((x, y)): the rover's start cell; default the classic start (0, 2) where the
      layout is classic, else ``(0, n // 2)``.
    - ``distance`` ("euclidean" | "manhattan"): the sensor's distance. Euclidean follows the
      thesis text; "manhattan" reproduces the code the thesis ran.
    - ``layout_seed`` (int, 0): seed of the generated layout (only without ``rock_positions``).
    - ``render_mode`` (None | "ansi" | "human" | "rgb_array"): a text grid (returned / printed),
      or an image of the grid that shows what the agent does not see: every rock coloured by
      its true quality (green good, red bad, grey once sampled), the rover, the exit and the
      last check's reading.

    ``gym.make("guided_rl/RockSample-4-4-v0")``, ``gym.make("guided_rl/RockSample-5-7-v0")``
    and ``gym.make("guided_rl/RockSample-v0", n=7, k=8, rock_positions=[...], start=(0, 3))``.

    ## Version History
    - v0: initial version (classic layouts, gym-pomdp semantics, 100-step truncation).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["human", "ansi", "rgb_array"],
        "render_fps": 4,
    }

    def __init__(
        self,
        n: int = 4,
        k: int = 4,
        rock_positions: Sequence[tuple[int, int]] | None = None,
        start: tuple[int, int] | None = None,
        distance: str = "euclidean",
        layout_seed: int = 0,
        render_mode: str | None = None,
    ):
        for name, value, least in (("n", n, 1), ("k", k, 1)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < least:
                raise ValueError(f"{name} must be an int >= {least}, got {value!r}")
        n, k = int(n), int(k)
        if k > n * n:
            raise ValueError(f"k={k} rocks do not fit on a {n}x{n} grid (at most {n * n})")
        if distance not in ("euclidean", "manhattan"):
            raise ValueError(f"distance must be 'euclidean' or 'manhattan', got {distance!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )

        classic = CLASSIC_LAYOUTS.get((n, k))
        if rock_positions is None:
            if classic is not None:
                rocks = classic[1]
            else:
                # A fixed pseudo-random layout: reproducible, independent of the episode seeds.
                cells = np.random.default_rng(layout_seed).choice(n * n, size=k, replace=False)
                rocks = tuple((int(c % n), int(c // n)) for c in cells)
        else:
            rocks = tuple(_as_cell(p, f"rock {i}", n) for i, p in enumerate(rock_positions))
            if len(rocks) != k:
                raise ValueError(f"rock_positions has {len(rocks)} rocks, but k={k}")
            if len(set(rocks)) != k:
                dup = next(p for p in rocks if rocks.count(p) > 1)
                raise ValueError(f"rock_positions must be distinct; {dup} appears more than once")
        if start is None:
            start = classic[0] if classic is not None and rock_positions is None else (0, n // 2)
        self.start = _as_cell(start, "start", n)

        self.n, self.k = n, k
        self.rock_positions: tuple[tuple[int, int], ...] = rocks
        self.distance = distance
        self.render_mode = render_mode

        self.action_space = spaces.Discrete(5 + k)
        self.observation_space = spaces.Box(0.0, 2.0, shape=(k + 2 * n + 1,), dtype=np.float32)

        #: rock-value dims: what the partial view hides (zeros there).
        self.hidden_indices: tuple[int, ...] = tuple(range(k))
        #: index in the view before which a history wrapper inserts the previous action.
        self.history_action_position: int = k + 2 * n

        # Per-cell rock index (-1: empty) and per-rock, per-cell correctness probability,
        # precomputed so that step() is a few scalar operations.
        self._rock_at = np.full((n, n), -1, dtype=np.int64)
        for i, (x, y) in enumerate(rocks):
            self._rock_at[x, y] = i
        xs, ys = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        self._accuracy = np.empty((k, n, n), dtype=np.float64)
        for i, (rx, ry) in enumerate(rocks):
            dx, dy = np.abs(xs - rx), np.abs(ys - ry)
            d = np.hypot(dx, dy) if distance == "euclidean" else (dx + dy).astype(np.float64)
            self._accuracy[i] = self.check_accuracy_for(d)

        self._pos = self.start
        self._values = np.zeros(k, dtype=np.float32)  # 2 good, 1 bad, 0 sampled
        self._reading = _READ_NONE
        self._last_action: int | None = None

    def full_information_value(self, gamma: float = 0.95, horizon: int = 100) -> float:
        """Expected discounted return (``gamma``, the reported metric's) of the best policy that
        sees the rock values: an upper bound for any agent of the POMDP.

        Exact dynamic programming over the rover's cell and the set of good rocks not yet
        sampled, ``horizon`` steps (the registered time limit), averaged over the ``2^k``
        equally likely rock qualities. Checks, bad samples and bumps are never better than
        moving on, so only moves, the exit and good samples are considered. RockSample(4,4):
        22.41 (``tests/test_envs.py``).
        """
        n, k = self.n, self.k
        masks = np.arange(1 << k)
        value = np.zeros((n, n, 1 << k))  # value[x, y, good rocks left] with h steps to go
        for _ in range(horizon):
            east = np.full_like(value, _EXIT_REWARD)
            east[:-1] = gamma * value[1:]
            north, south, west = (np.full_like(value, _PENALTY) for _ in range(3))
            north[:, :-1] = gamma * value[:, 1:]
            south[:, 1:] = gamma * value[:, :-1]
            west[1:] = gamma * value[:-1]
            best = np.maximum(np.maximum(east, north), np.maximum(south, west))
            for i, (x, y) in enumerate(self.rock_positions):
                good = (masks >> i) & 1 == 1
                sample = _GOOD_REWARD + gamma * value[x, y, masks & ~(1 << i)]
                best[x, y] = np.where(good, np.maximum(best[x, y], sample), best[x, y])
            value = best
        return float(value[self.start].mean())

    def exit_value(self, gamma: float = 0.95) -> float:
        """Discounted return of leaving East at once: the first policy an agent that cannot
        see the rocks learns (RockSample(4,4): ``10 * 0.95^3`` = 8.574)."""
        return _EXIT_REWARD * gamma ** (self.n - 1 - self.start[0])

    @staticmethod
    def check_accuracy_for(d: float | np.ndarray) -> float | np.ndarray:
        """Probability ``(1 + 2^(-d/20)) / 2`` that a check at distance ``d`` reads correctly."""
        return (
            1.0 + np.power(2.0, -np.asarray(d, dtype=np.float64) / _HALF_EFFICIENCY_DISTANCE)
        ) / 2.0

    def check_accuracy(self, rock: int, position: tuple[int, int] | None = None) -> float:
        """Probability that checking ``rock`` from ``position`` (default: the rover's) is right."""
        x, y = self._pos if position is None else position
        return float(self._accuracy[rock, x, y])

    def distance_to(self, rock: int, position: tuple[int, int] | None = None) -> float:
        """Sensor distance (Euclidean or Manhattan, per ``distance``) from the rover to ``rock``."""
        x, y = self._pos if position is None else position
        rx, ry = self.rock_positions[rock]
        dx, dy = abs(x - rx), abs(y - ry)
        return math.hypot(dx, dy) if self.distance == "euclidean" else float(dx + dy)

    @property
    def position(self) -> tuple[int, int]:
        """The rover's cell ``(x, y)``."""
        return self._pos

    @property
    def rock_values(self) -> np.ndarray:
        """True rock values (copy): 2 good, 1 bad, 0 sampled."""
        return self._values.copy()

    def _full_view(self) -> np.ndarray:
        n, k = self.n, self.k
        obs = np.zeros(k + 2 * n + 1, dtype=np.float32)
        obs[:k] = self._values
        obs[k + self._pos[0]] = 1.0
        obs[k + n + self._pos[1]] = 1.0
        obs[-1] = self._reading
        return obs

    def _views(self) -> tuple[np.ndarray, dict[str, Any]]:
        full = self._full_view()
        partial = full.copy()
        partial[: self.k] = 0.0
        return partial, {"full_obs": full}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: rover at ``start``, rock qualities drawn anew (p = 0.5 good)."""
        super().reset(seed=seed)
        self._pos = self.start
        good = self.np_random.random(self.k) < 0.5
        self._values = np.where(good, _GOOD, _BAD).astype(np.float32)
        self._reading = _READ_NONE
        self._last_action = None
        if self.render_mode == "human":
            self.render()
        return self._views()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action``; see the class docstring for rewards and termination."""
        a = int(action)
        if not 0 <= a < 5 + self.k:
            raise ValueError(f"action {action!r} is outside Discrete({5 + self.k})")
        x, y = self._pos
        n = self.n
        reward, terminated = 0.0, False
        self._reading = _READ_NONE
        if a == EAST:
            if x == n - 1:
                reward, terminated = _EXIT_REWARD, True
            else:
                self._pos = (x + 1, y)
        elif a == NORTH:
            if y == n - 1:
                reward, terminated = _PENALTY, True
            else:
                self._pos = (x, y + 1)
        elif a == SOUTH:
            if y == 0:
                reward, terminated = _PENALTY, True
            else:
                self._pos = (x, y - 1)
        elif a == WEST:
            if x == 0:
                reward, terminated = _PENALTY, True
            else:
                self._pos = (x - 1, y)
        elif a == SAMPLE:
            rock = int(self._rock_at[x, y])
            if rock < 0 or self._values[rock] == _SAMPLED:
                reward, terminated = _PENALTY, True
            else:
                reward = _GOOD_REWARD if self._values[rock] == _GOOD else _BAD_REWARD
                self._values[rock] = _SAMPLED
        else:
            rock = a - 5
            good = self._values[rock] == _GOOD  # a sampled rock reads like a bad one
            correct = self.np_random.random() < self._accuracy[rock, x, y]
            self._reading = _READ_GOOD if good == correct else _READ_BAD
        self._last_action = a
        obs, info = self._views()
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    def render(self) -> str | np.ndarray | None:
        """Text grid, top row y = n-1: ``@`` rover, ``G``/``B`` good/bad rock, ``s`` sampled.

        Returns the string for ``render_mode="ansi"``, prints it for ``"human"``, returns an
        ``(H, W, 3)`` uint8 image for ``"rgb_array"``.
        """
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='ansi', 'human' or "
                "'rgb_array'"
            )
            return None
        if self.render_mode == "rgb_array":
            return self._render_image()
        symbol = {_GOOD: "G", _BAD: "B", _SAMPLED: "s"}
        rows = []
        for y in range(self.n - 1, -1, -1):
            cells = []
            for x in range(self.n):
                rock = int(self._rock_at[x, y])
                c = "." if rock < 0 else symbol[float(self._values[rock])]
                if (x, y) == self._pos:
                    c = "@" if rock < 0 else f"@{c}"
                cells.append(f"{c:>2}")
            rows.append(f"{y} |" + " ".join(cells) + " | exit")
        rows.append("   " + " ".join(f"{x:>2}" for x in range(self.n)))
        reading = {_READ_NONE: "none", _READ_BAD: "bad", _READ_GOOD: "good"}[self._reading]
        rows.append(f"last action: {self._last_action}, reading: {reading}")
        text = "\n".join(rows) + "\n"
        if self.render_mode == "human":
            print(text, end="")
            return None
        return text

    _CELL = 48

    def _render_image(self) -> np.ndarray:
        from PIL import Image, ImageDraw

        cell, n = self._CELL, self.n
        width, height = (n + 1) * cell, n * cell + 2 * cell // 2 + 8
        image = Image.new("RGB", (width, height), (245, 245, 240))
        draw = ImageDraw.Draw(image)
        top = lambda y: (n - 1 - y) * cell  # noqa: E731  (row y = n-1 at the top)
        draw.rectangle([n * cell, 0, width - 1, n * cell - 1], fill=(255, 236, 170))
        draw.text((n * cell + 6, n * cell // 2 - 6), "exit", fill=(120, 90, 0))
        for i in range(n + 1):
            draw.line([i * cell, 0, i * cell, n * cell], fill=(190, 190, 190))
            draw.line([0, i * cell, n * cell, i * cell], fill=(190, 190, 190))
        colours = {_GOOD: (60, 170, 75), _BAD: (205, 60, 50), _SAMPLED: (150, 150, 150)}
        for rock, (x, y) in enumerate(self.rock_positions):
            value = float(self._values[rock])
            box = [x * cell + 8, top(y) + 8, x * cell + cell - 8, top(y) + cell - 8]
            draw.rectangle(box, fill=colours[value])
            label = f"{rock}" + (" s" if value == _SAMPLED else "")
            draw.text((box[0] + 3, box[1] + 2), label, fill=(255, 255, 255))
        x, y = self._pos
        if x < n:
            draw.ellipse(
                [x * cell + 14, top(y) + 14, x * cell + cell - 14, top(y) + cell - 14],
                fill=(40, 90, 220),
                outline=(10, 30, 90),
            )
        reading = {_READ_NONE: "-", _READ_BAD: "bad", _READ_GOOD: "good"}[self._reading]
        action = "-" if self._last_action is None else str(self._last_action)
        draw.text((4, n * cell + 6), f"action {action}  reading {reading}", fill=(20, 20, 20))
        return np.asarray(image, dtype=np.uint8)
