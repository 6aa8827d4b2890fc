"""Teacher-student distillation by DAgger (Ross et al. 2011), as an SB3 on-policy algorithm.

A teacher trained on the full state (a ``full`` run) labels the states that a partial-history
student visits; the student learns to act like the teacher from the partial history alone.
In iteration ``i`` each environment step executes the teacher's action with probability
``beta_i = beta_decay ** i`` (the usual β-mixture: the first iteration is the teacher's own
rollouts) and the student's otherwise; every visited state goes into an aggregated dataset
(the newest ``dataset_size``) with the teacher's deterministic action, and the student is
fitted to it by maximum likelihood.

The observation is ``[partial history | full history]``
(:class:`guided_rl.wrappers.critic.CriticObservation`): the teacher reads the full part, the
student's policy (:class:`guided_rl.algos.asymmetric.AsymmetricActorCriticPolicy`) only the
partial one. Test environments hold zeros in the full part, and the teacher acts only inside
``collect_rollouts``: a test episode is the student's alone.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import obs_as_tensor

from guided_rl.algos.asymmetric import AsymmetricActorCriticPolicy
from guided_rl.algos.baselines import RunningObsFilter, update_obs_filters, with_obs_filter
from guided_rl.algos.optim import with_foreach_adam

# rows of the dataset whose features are computed in one call (a Hopper chunk is about 30 MB)
_FEATURE_CHUNK = 50_000


class DemonstrationSet:
    """The aggregated dataset: the newest ``size`` (student observation, teacher action) pairs.

    Plain arrays, so a checkpoint pickles it as it pickles a replay buffer; only the rows
    filled so far are pickled (a fresh set is mostly empty: 200,000 rows of a Hopper history
    are about 100 MB), and unpickling allocates the rest again as zeros.
    """

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        if not self.full:
            n = self.pos
            state["observations"], state["actions"] = self.observations[:n], self.actions[:n]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if not self.full:
            for name in ("observations", "actions"):
                filled = getattr(self, name)
                whole = np.zeros((self.size, *filled.shape[1:]), filled.dtype)
                whole[: len(filled)] = filled
                setattr(self, name, whole)

    def __init__(self, size: int, obs_dim: int, action_shape: tuple[int, ...], discrete: bool):
        self.size = int(size)
        self.observations = np.zeros((self.size, obs_dim), np.float32)
        dtype = np.int64 if discrete else np.float32
        self.actions = np.zeros((self.size, *action_shape), dtype)
        self.pos = 0
        self.full = False

    def __len__(self) -> int:
        return self.size if self.full else self.pos

    def add(self, observations: np.ndarray, actions: np.ndarray) -> None:
        """Append one row per environment (the oldest rows go once the set is full)."""
        rows = (self.pos + np.arange(len(observations))) % self.size
        self.observations[rows] = observations
        self.actions[rows] = actions
        self.full = self.full or self.pos + len(rows) >= self.size
        self.pos = int(rows[-1] + 1) % self.size


def imitation_bound(inputs: np.ndarray, labels: np.ndarray) -> tuple[float, int]:
    """How much of a teacher's discrete labels any deterministic policy of the student's
    ``inputs`` can match: ``(share, distinct inputs)``.

    Rows with the same input (bit for bit) are one input to any student, so at best it gives
    each input that input's most frequent label; ``share`` is the matched labels' share of all.
    Below 1, the teacher's actions depend on what the input does not hold (the imitation gap
    of a partial-history student: the teacher's actions differ between states whose histories
    it cannot tell apart). Only discrete inputs repeat: with continuous ones nearly every row
    is its own input and the share is 1 whatever the teacher does, so read it with the count.
    """
    rows = np.ascontiguousarray(inputs).reshape(len(inputs), -1)
    # each row's bytes in a dict: exact, and a hundredth of np.unique(rows, axis=0)'s time
    index: dict[bytes, int] = {}
    which = np.fromiter(
        (index.setdefault(row.tobytes(), len(index)) for row in rows), np.int64, len(rows)
    )
    _, label = np.unique(np.asarray(labels).reshape(len(labels)), return_inverse=True)
    pairs, counts = np.unique(which * (label.max() + 1) + label, return_counts=True)
    best = np.zeros(which.max() + 1, dtype=np.int64)
    np.maximum.at(best, pairs // (label.max() + 1), counts)
    return float(best.sum() / len(rows)), int(len(best))


class DAgger(OnPolicyAlgorithm):
    """DAgger: a partial-history student imitating a full-state teacher (module docstring).

    Args:
        policy: the student's policy, an :class:`AsymmetricActorCriticPolicy` (``"MlpPolicy"``)
            whose ``actor_input`` is the partial history; its value head is unused.
        env: the training environments, emitting ``[partial history | full history]``.
        teacher: the teacher's run folder (a ``full`` run of the same task and history).
        n_steps: steps per environment per iteration.
        batch_size: minibatch of the student's fit on the aggregated dataset.
        n_epochs: passes over the dataset per iteration.
        learning_rate: Adam's step size of the fit.
        beta_decay: ``beta_i = beta_decay ** i``; 0 gives the student's rollouts from the
            second iteration on, 1 the teacher's only (behaviour cloning).
        dataset_size: the newest pairs kept.
        gamma: discount (unused by the fit; kept for SB3's bookkeeping).
        imitation_bound_every: with discrete actions, every this many fits (the first
            included; 0: never) log ``distill/imitation_bound`` and ``distill/distinct_inputs``
            of the dataset (:func:`imitation_bound`) in SB3's logs (``sb3/``, TensorBoard):
            the most of the teacher's labels any student of the partial history can match.
            It costs about a tenth of a fit of 200,000 rows.

    The student reads its inputs through a running mean/std filter (trpo_mpi's: clip ±5),
    updated once per iteration from that iteration's rollout, before the fit: the teachers
    grl trains (COPOS, TRPO and PPO in the baselines style) normalise theirs, and a fit on raw
    Hopper or LunarLander observations would compare the methods with another network.
    ``policy_kwargs`` with a ``features_extractor_class`` of its own replaces it.
    """

    policy_aliases = {"MlpPolicy": AsymmetricActorCriticPolicy}  # noqa: RUF012

    def __init__(
        self,
        policy: Any,
        env: Any,
        teacher: str | None = None,
        n_steps: int = 2048,
        batch_size: int = 256,
        n_epochs: int = 10,
        learning_rate: float = 1e-3,
        beta_decay: float = 0.5,
        dataset_size: int = 200_000,
        gamma: float = 0.99,
        imitation_bound_every: int = 10,
        policy_kwargs: dict[str, Any] | None = None,
        seed: int | None = None,
        device: str = "auto",
        verbose: int = 0,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        if not 0.0 <= float(beta_decay) <= 1.0:
            raise ValueError(f"beta_decay must lie in [0, 1], got {beta_decay}")
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=1.0,
            ent_coef=0.0,
            vf_coef=0.0,
            max_grad_norm=10.0,
            use_sde=False,
            sde_sample_freq=-1,
            policy_kwargs=with_foreach_adam(
                with_obs_filter(policy_kwargs, clip=5.0, var_floor=1e-2, count0=1e-2)
            ),
            seed=seed,
            device=device,
            verbose=verbose,
            _init_setup_model=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete),
            **kwargs,
        )
        self.teacher = None if teacher is None else str(teacher)
        self.batch_size = int(batch_size)
        self.n_epochs = int(n_epochs)
        self.beta_decay = float(beta_decay)
        self.dataset_size = int(dataset_size)
        self.imitation_bound_every = int(imitation_bound_every)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._teacher_model = None
        self.actor_size = int(self.policy_kwargs["actor_input"][1])
        discrete = isinstance(self.action_space, spaces.Discrete)
        self.replay_buffer = DemonstrationSet(
            self.dataset_size, self.actor_size, self.action_space.shape, discrete
        )

    def _excluded_save_params(self) -> list[str]:
        # The teacher is reloaded from its folder; the dataset goes into checkpoints only.
        return [*super()._excluded_save_params(), "_teacher_model"]

    @property
    def teacher_model(self):
        """The teacher's model, loaded from its folder when first needed (a trained student
        plays and evaluates without it)."""
        if self._teacher_model is None:
            from guided_rl.experiments.loading import load

            if self.teacher is None:
                raise ValueError("DAgger needs teacher=RUN (the folder of a full run) to train")
            # Building the teacher initialises a network: keep the training's generators as
            # they were, so a resumed run (which loads it later) draws what the first did.
            saved = th.get_rng_state(), np.random.get_state(), random.getstate()
            try:
                self._teacher_model = load(self.teacher).model
            finally:
                th.set_rng_state(saved[0])
                np.random.set_state(saved[1])
                random.setstate(saved[2])
        return self._teacher_model

    @property
    def beta(self) -> float:
        """The teacher's share of this iteration's executed actions."""
        iteration = self.num_timesteps // (self.n_steps * self.n_envs)
        return self.beta_decay**iteration

    def teacher_actions(self, observations: np.ndarray) -> np.ndarray:
        """The teacher's deterministic actions on the full part of ``observations``."""
        actions, _ = self.teacher_model.predict(
            observations[:, self.actor_size :], deterministic=True
        )
        return actions

    def _count_taught_steps(self, use_teacher: np.ndarray, dones: np.ndarray, infos) -> None:
        """An episode's ``full_share`` in ``episodes.csv`` is the share of its steps that acted
        on the full state: here the teacher's actions, so that a report sees training episodes
        a teacher played (at the end of training only when ``beta_decay`` is near 1). The counts
        are attributes of the model, hence in its checkpoints."""
        # Made here, not in _setup_model: SB3's load calls that after restoring the attributes.
        if getattr(self, "_taught", None) is None or len(self._taught) != len(use_teacher):
            self._taught = np.zeros(len(use_teacher))
            self._episode_steps = np.zeros(len(use_teacher))
        self._taught += use_teacher
        self._episode_steps += 1
        for i in np.flatnonzero(dones):
            episode = infos[i].setdefault("grl_episode", {})
            episode["full_share"] = float(self._taught[i] / self._episode_steps[i])
            self._taught[i] = self._episode_steps[i] = 0.0

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        assert self._last_obs is not None, "No previous observation was provided"
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        beta = self.beta
        discrete = isinstance(self.action_space, spaces.Discrete)
        n_steps = 0
        taught = 0
        while n_steps < n_rollout_steps:
            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)
                actions, values, log_probs = self.policy(obs_tensor)
            student = actions.cpu().numpy()
            teacher = self.teacher_actions(self._last_obs).reshape(student.shape)
            # the global numpy generator: seeded by the run and restored by its checkpoints
            use_teacher = np.random.random(env.num_envs) < beta
            mask = use_teacher.reshape(-1, *([1] * (student.ndim - 1)))
            executed = np.where(mask, teacher, student)
            self.replay_buffer.add(self._last_obs[:, : self.actor_size], teacher)
            clipped = executed
            if isinstance(self.action_space, spaces.Box):
                clipped = np.clip(executed, self.action_space.low, self.action_space.high)
            new_obs, rewards, dones, infos = env.step(clipped)
            self.num_timesteps += env.num_envs
            self._count_taught_steps(use_teacher, dones, infos)
            taught += int(use_teacher.sum())
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            buffered = executed.reshape(-1, 1) if discrete else executed
            rollout_buffer.add(
                self._last_obs, buffered, rewards, self._last_episode_starts, values, log_probs
            )
            self._last_obs = new_obs
            self._last_episode_starts = dones
        self.logger.record("distill/beta", beta)
        # progress.csv's full_share: the share of this rollout's steps that acted on the full
        # state, the teacher's (the student's own samples carry flag 0 throughout)
        self.rollout_full_share = taught / (n_steps * env.num_envs)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _fit_features(self, n: int) -> th.Tensor | None:
        """The student's features of the first ``n`` dataset rows, computed once per fit, or
        ``None`` where its features extractor must run inside the fit.

        The running filter (and a plain flatten) has no parameters, no randomness and fixed
        statistics during a fit, and acts element by element: its output for a row does not
        depend on the minibatch the row is in, so computing it once gives every minibatch the
        same features, bit for bit (``benchmarks/bench_distill.py``; a Hopper dataset of 200,000
        rows holds about 120 MB of them during the fit). Rows get the zeros of a test episode
        in the full part (the student reads the partial part only)."""
        extractor = self.policy.pi_features_extractor
        if not isinstance(extractor, (RunningObsFilter, FlattenExtractor)):
            return None
        data = self.replay_buffer
        pad = self.observation_space.shape[0] - self.actor_size
        chunks = []
        with th.no_grad():
            for start in range(0, n, _FEATURE_CHUNK):
                part = th.as_tensor(data.observations[start : min(n, start + _FEATURE_CHUNK)])
                obs = th.cat([part, part.new_zeros(len(part), pad)], 1).to(self.device)
                chunks.append(self.policy.extract_features(obs, extractor))
        return th.cat(chunks)

    def _minibatch_distribution(self, idx: th.Tensor, features: th.Tensor | None):
        """π(·|dataset rows ``idx``, on the model's device) of the student, from precomputed
        features where there are some."""
        if features is None:
            data = self.replay_buffer
            width = self.observation_space.shape[0] - self.actor_size
            pad = np.zeros((len(idx), width), np.float32)
            obs = np.concatenate([data.observations[idx.cpu().numpy()], pad], 1)
            return self.policy.get_distribution(th.as_tensor(obs, device=self.device))
        rows = th.index_select(features, 0, idx)  # faster than features[idx]
        latent = self.policy.mlp_extractor.forward_actor(rows)
        return self.policy._get_action_dist_from_latent(latent)

    def train(self) -> None:
        """Fit the student to the aggregated dataset by maximum likelihood."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        # This iteration's observations move the input filter first (as TRPO's does), so
        # the fit and the next rollout see the same statistics.
        update_obs_filters(
            self.policy,
            th.as_tensor(self.rollout_buffer.observations).reshape(
                -1, *self.observation_space.shape
            ),
        )
        data = self.replay_buffer
        n = len(data)
        if n == 0:
            return
        discrete = isinstance(self.action_space, spaces.Discrete)
        features = self._fit_features(n)
        labels = th.as_tensor(data.actions[:n], device=self.device)
        if discrete:
            labels = labels.flatten()
        parameters = list(self.policy.parameters())  # walking the modules costs a step's tenth
        losses = []
        for _ in range(self.n_epochs):
            order = np.random.permutation(n)
            for start in range(0, n, self.batch_size):
                idx = th.as_tensor(order[start : start + self.batch_size], device=self.device)
                distribution = self._minibatch_distribution(idx, features)
                loss = -distribution.log_prob(th.index_select(labels, 0, idx)).mean()
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(parameters, self.max_grad_norm)
                self.policy.optimizer.step()
                losses.append(float(loss.detach()))
        self._n_updates += self.n_epochs
        self.logger.record("distill/nll", float(np.mean(losses)))
        self.logger.record("distill/dataset", n)
        every, fits = self.imitation_bound_every, self._n_updates // self.n_epochs
        if discrete and every > 0 and (fits - 1) % every == 0:
            share, inputs = imitation_bound(data.observations[:n], data.actions[:n])
            self.logger.record("distill/imitation_bound", share)
            self.logger.record("distill/distinct_inputs", inputs)
        self.logger.record("train/n_updates", self._n_updates)
