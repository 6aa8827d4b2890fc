"""History of frames with the full and the partial rendering kept side by side.

The convention is described in ``docs/guidance.md``, "Views and frames".

A frame at step t is ``[flag_t, view_t, prev_action_t]`` (RockSample puts the previous action
before the sensor reading, see ``history_action_position``). The observation is the last
``length`` frames, newest first, zero-padded before the episode start.

The wrapper keeps *both* histories, the one rendered from the full view (flag 1) and the one
rendered from the partial view (flag 0), so it can emit either for any step. What it emits is
decided by its *mode*:

- ``"partial"``: always the partial history (test time, the ``partial`` regime);
- ``"full"``: always the full history (the ``full`` regime; on-policy guidance switches the
  mode of each environment within an iteration);
- ``"mixed"``: before every transition a Bernoulli(``p_full``) draw from the wrapper's own
  generator decides the mode of that transition (off-policy guidance,
  ``docs/guidance.md``, "Mixing").

Because a sample is rendered as a whole, a partial sample never carries a hidden value in any
of its frames and all its flags are 0.
"""

from __future__ import annotations

import copy
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from guided_rl.wrappers.partial import derived_generator

Mode = Literal["full", "partial", "mixed"]
MODES: tuple[str, ...] = ("full", "partial", "mixed")


# Spawn key of the per-sample mode draws (guided SAC), apart from the base env's stream.
_MODE_SPAWN_KEY = (0x6D6F6465,)  # "mode"


class HistoryObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Turn a task with a partial observation and ``info["full_obs"]`` into a history of frames.

    Args:
        env: an environment whose observation is the partial view and whose ``info["full_obs"]``
            is the full view of the same step (every ``guided_rl`` task; wrap your own env with
            :class:`guided_rl.wrappers.partial.MaskedObservation` and friends). An env without
            ``info["full_obs"]`` is accepted only in ``"partial"`` mode.
        length: number of frames (the current one and ``length - 1`` before it). The thesis
            uses 5.
        include_flag: put the full/partial flag in front of every frame.
        include_prev_action: put the previous action in every frame (one-hot for ``Discrete``,
            clipped to the bounds for ``Box``).
        action_position: index in the view before which the previous action is inserted;
            ``None`` asks the env (``history_action_position``, RockSample) and falls back to
            the end of the view.
        mode: ``"partial"``, ``"full"`` or ``"mixed"`` (see the module docstring).
        p_full: probability of a full transition in ``"mixed"`` mode.
        record_transitions: add ``info["grl_transition"]`` with both renderings of the
            observation the action was taken on and of the next observation, and the mode of the
            transition (what :class:`guided_rl.guidance.buffer.GuidedReplayBuffer` stores).
        clear_on_reset: zero the frames at every reset (default). ``False`` keeps the previous
            episode's last frames behind the first one of the next episode (its previous action
            is then 0), as the original LunarLander-POMDP code did (docs/results.md, ablations).

    Step info keys:
        ``full_obs`` / ``partial_obs``: both renderings of the returned observation's history;
        ``grl_mode``: the mode the returned observation was rendered in;
        ``grl_episode`` (last step of an episode only): ``{"full_samples", "samples",
        "full_share"}`` counting the observations the agent acted on in that episode.
    """

    def __init__(
        self,
        env: gym.Env,
        length: int = 5,
        include_flag: bool = True,
        include_prev_action: bool = True,
        action_position: int | None = None,
        mode: Mode = "partial",
        p_full: float = 1.0,
        record_transitions: bool = False,
        clear_on_reset: bool = True,
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self,
            length=length,
            include_flag=include_flag,
            include_prev_action=include_prev_action,
            action_position=action_position,
            mode=mode,
            p_full=p_full,
            record_transitions=record_transitions,
            clear_on_reset=clear_on_reset,
        )
        gym.Wrapper.__init__(self, env)
        if not isinstance(length, (int, np.integer)) or length < 1:
            raise ValueError(f"history length must be an integer >= 1, got {length!r}")
        view_space = env.observation_space
        if not isinstance(view_space, spaces.Box) or len(view_space.shape) != 1:
            raise ValueError(
                f"HistoryObservation needs a flat Box observation space, got {view_space}"
            )
        self.length = int(length)
        self.include_flag = bool(include_flag)
        self.include_prev_action = bool(include_prev_action)
        self.record_transitions = bool(record_transitions)
        self.clear_on_reset = bool(clear_on_reset)
        view_size = view_space.shape[0]

        if action_position is None:
            try:
                action_position = env.get_wrapper_attr("history_action_position")
            except AttributeError:
                action_position = None
        if action_position is None:
            action_position = view_size
        if not 0 <= int(action_position) <= view_size:
            raise ValueError(
                f"action_position {action_position} lies outside the view of size {view_size}"
            )
        self.action_position = int(action_position)

        act_space = env.action_space
        if isinstance(act_space, spaces.Discrete):
            self._action_size = int(act_space.n)
            act_low = np.zeros(self._action_size, np.float32)
            act_high = np.ones(self._action_size, np.float32)
        elif isinstance(act_space, spaces.Box):
            self._action_size = int(np.prod(act_space.shape))
            act_low = np.asarray(act_space.low, np.float32).ravel()
            act_high = np.asarray(act_space.high, np.float32).ravel()
        else:
            raise ValueError(
                f"HistoryObservation supports Discrete and Box action spaces, got {act_space}"
            )
        if not self.include_prev_action:
            self._action_size = 0
            act_low = act_high = np.zeros(0, np.float32)

        # Frame layout: [flag][view[:pos]][prev action][view[pos:]]
        self._flag_size = 1 if self.include_flag else 0
        pos = self.action_position
        self._view_slices = (
            slice(self._flag_size, self._flag_size + pos),
            slice(self._flag_size + pos + self._action_size, None),
        )
        self._action_slice = slice(self._flag_size + pos, self._flag_size + pos + self._action_size)
        self.frame_size = self._flag_size + view_size + self._action_size

        v_low = np.asarray(view_space.low, np.float32)
        v_high = np.asarray(view_space.high, np.float32)
        zero = np.zeros(1, np.float32)
        one = np.ones(1, np.float32)
        frame_low = np.concatenate([zero[: self._flag_size], v_low[:pos], act_low, v_low[pos:]])
        frame_high = np.concatenate([one[: self._flag_size], v_high[:pos], act_high, v_high[pos:]])
        # Frames before the episode start are zeros: the bounds must admit them.
        frame_low = np.minimum(frame_low, 0.0)
        frame_high = np.maximum(frame_high, 0.0)
        self.observation_space = spaces.Box(
            low=np.tile(frame_low, self.length),
            high=np.tile(frame_high, self.length),
            dtype=np.float32,
        )

        # One array for both renderings (0: partial, 1: full): a step shifts and writes both at
        # once. ``_histories`` holds views into it.
        self._stack = np.zeros((2, self.length, self.frame_size), np.float32)
        self._histories = {"partial": self._stack[0], "full": self._stack[1]}
        # The view goes in as two contiguous pieces, around the previous action (slices, not an
        # index array: the write happens at every step).
        self._view_split = pos
        self._discrete_actions = isinstance(act_space, spaces.Discrete)
        self._act_low = act_low if isinstance(act_space, spaces.Box) else None
        self._act_high = act_high if isinstance(act_space, spaces.Box) else None
        self._has_full = False
        self._mode: str = "partial"
        self.set_mode(mode)
        self.set_p_full(p_full)
        self._emitted = "partial"
        self._mode_rng = np.random.default_rng()
        self._full_samples = 0
        self._samples = 0

    # ------------------------------------------------------------------ control
    @property
    def mode(self) -> str:
        """The current mode: ``"full"``, ``"partial"`` or ``"mixed"``."""
        return self._mode

    def set_mode(self, mode: Mode) -> None:
        """Choose what the following steps emit (see the module docstring)."""
        if mode not in MODES:
            raise ValueError(f"unknown history mode {mode!r}; expected one of {MODES}")
        self._mode = mode

    def set_p_full(self, p_full: float) -> None:
        """Probability that a transition is rendered full in ``"mixed"`` mode."""
        if not 0.0 <= float(p_full) <= 1.0:
            raise ValueError(f"p_full must lie in [0, 1], got {p_full}")
        self.p_full = float(p_full)

    def set_record_transitions(self, record: bool) -> None:
        """Add ``info["grl_transition"]`` to every step (needed by the guided replay buffer)."""
        self.record_transitions = bool(record)

    def render_observation(self, mode: Literal["full", "partial"] | None = None) -> np.ndarray:
        """Re-render the current observation, as if the last step had emitted it in ``mode``.

        ``None`` draws the mode as the next step would (``"mixed"`` draws a fresh Bernoulli).
        Guidance calls this at the start of an on-policy iteration so that its first sample
        has the right rendering; the episode's full-sample count follows the change.
        """
        new = self._next_emission() if mode is None else mode
        if new not in ("full", "partial"):
            raise ValueError(f"render_observation takes 'full' or 'partial', got {mode!r}")
        self._check_full_available(new)
        self._full_samples += (new == "full") - (self._emitted == "full")
        self._emitted = new
        return self._histories[new].ravel().copy()

    def split_frames(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Split an emitted observation into ``(flags, views, prev_actions)``, newest first.

        Shapes ``(length,)``, ``(length, view size)``, ``(length, action size)``; flags are all 0
        when the history has none.
        """
        frames = np.asarray(obs).reshape(self.length, self.frame_size)
        flags = frames[:, 0] if self._flag_size else np.zeros(self.length, frames.dtype)
        views = np.concatenate(
            [frames[:, self._view_slices[0]], frames[:, self._view_slices[1]]], 1
        )
        return flags, views, frames[:, self._action_slice]

    def newest_view(self, obs: np.ndarray) -> np.ndarray:
        """The newest frame's view of an emitted (flat) observation: ``split_frames(obs)[1][0]``
        without splitting the other frames (the critic reads it at every step)."""
        head, tail = self._view_slices
        newest = np.asarray(obs)[: self.frame_size]
        return np.concatenate([newest[head], newest[tail]])

    _STATE = (
        "_histories",
        "_has_full",
        "_mode",
        "p_full",
        "_emitted",
        "_mode_rng",
        "_full_samples",
        "_samples",
        "record_transitions",
    )

    def get_state(self) -> dict[str, Any]:
        """Everything a checkpoint needs to continue this wrapper exactly (copies)."""
        return {name: copy.deepcopy(getattr(self, name)) for name in self._STATE}

    def set_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`get_state`."""
        for name in self._STATE:
            if name == "_histories":  # write into the stack: the views must stay views
                for mode, history in state[name].items():
                    self._histories[mode][...] = history
            else:
                setattr(self, name, copy.deepcopy(state[name]))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        view, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            # Own generator for the mode draws: the base env's randomness stays untouched, and
            # its own spawn key keeps the draws from replaying the base env's (Gymnasium seeds
            # np_random from SeedSequence(seed) too).
            self._mode_rng = derived_generator(seed, _MODE_SPAWN_KEY)
        if self.clear_on_reset:
            self._stack.fill(0.0)
        full_view = info.get("full_obs")
        self._has_full = full_view is not None
        self._push(view, full_view, None)
        self._emitted = self._next_emission()
        self._check_full_available(self._emitted)
        self._full_samples = int(self._emitted == "full")
        self._samples = 1
        return self._emit(info)

    def step(self, action):
        if self.record_transitions:
            previous = {k: h.ravel().copy() for k, h in self._histories.items()}
            transition_mode = self._emitted
        view, reward, terminated, truncated, info = self.env.step(action)
        self._push(view, info.get("full_obs"), action)
        if self.record_transitions:
            info["grl_transition"] = {
                "mode": transition_mode,
                "obs_full": previous["full"],
                "obs_partial": previous["partial"],
                "next_full": self._histories["full"].ravel().copy(),
                "next_partial": self._histories["partial"].ravel().copy(),
            }
        self._emitted = self._next_emission()
        self._check_full_available(self._emitted)
        if terminated or truncated:
            info["grl_episode"] = {
                "full_samples": self._full_samples,
                "samples": self._samples,
                "full_share": self._full_samples / self._samples,
            }
        else:
            # The returned observation is acted on: it is a sample of this episode.
            self._samples += 1
            self._full_samples += self._emitted == "full"
        obs, info = self._emit(info)
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ internals
    def _next_emission(self) -> str:
        if self._mode == "mixed":
            return "full" if self._mode_rng.random() < self.p_full else "partial"
        return self._mode

    def _check_full_available(self, mode: str) -> None:
        if mode == "full" and not self._has_full:
            raise ValueError(
                "the full view is needed (mode 'full'/'mixed', i.e. the full or guided regime) "
                'but the environment gives no info["full_obs"]; wrap it with '
                "guided_rl.wrappers.partial.MaskedObservation, FunctionObservation or "
                "NoisyObservation to describe its partial view"
            )

    def _push(self, view, full_view, action) -> None:
        """Shift both histories by one frame and write the new frame at the front."""
        stack = self._stack
        if self.length > 1:
            stack[:, 1:] = stack[:, :-1]  # numpy buffers overlapping copies
        front = stack[:, 0]  # (2, frame): partial, full
        head, tail = self._view_slices
        split = self._view_split
        view = np.asarray(view, np.float32).ravel()
        front[0, head] = view[:split]
        front[0, tail] = view[split:]
        full_present = self._has_full and full_view is not None
        if full_present:
            full_view = np.asarray(full_view, np.float32).ravel()
            front[1, head] = full_view[:split]
            front[1, tail] = full_view[split:]
        else:
            front[1] = 0.0
        if self._action_size:
            actions = front[:, self._action_slice]
            if action is None:
                actions[...] = 0.0
            elif self._discrete_actions:
                actions[...] = 0.0
                actions[:, int(action)] = 1.0
            else:
                # minimum(maximum()) is np.clip without its dispatch cost (same values, NaN too)
                actions[...] = np.minimum(
                    np.maximum(np.asarray(action, np.float32).ravel(), self._act_low),
                    self._act_high,
                )
            if not full_present:
                actions[1] = 0.0
        if self._flag_size:
            front[0, 0] = 0.0
            front[1, 0] = 1.0 if full_present else 0.0

    def _emit(self, info: dict[str, Any]):
        info["partial_obs"] = self._histories["partial"].ravel().copy()
        if self._has_full:
            info["full_obs"] = self._histories["full"].ravel().copy()
        else:
            info.pop("full_obs", None)
        info["grl_mode"] = self._emitted
        return self._histories[self._emitted].ravel().copy(), info
