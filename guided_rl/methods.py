"""The ways of using privileged information that grl compares: one registry (docs/methods.md).

A *method* (the value of ``--regime``) says what the actor trains on, what the critic reads
and what the test sees. ``train``, ``sweep``, ``presets`` and ``report`` read this registry
and nothing else, so a new method is one entry here (plus what it needs to build, if it is
new) and its tests.

The actor's samples:
    ``partial``: always the partial history; ``full``: always the full history;
    ``guided``: full and partial samples mixed by the ``p_full`` schedule (the thesis's GRL).
The critic's input (on-policy: the value function; SAC: the Q-networks):
    ``actor``: the same observation as the actor (the thesis);
    ``full_history``: the full history (asymmetric actor-critic, Pinto et al. 2018);
    ``history_and_state``: the partial history and the full view of the current step
    (unbiased asymmetric actor-critic, Baisero & Amato 2022).
A teacher's method (``distill``) trains no critic: the full history is what its teacher reads.
"""

from __future__ import annotations

from dataclasses import dataclass

from guided_rl.suggest import did_you_mean

ACTOR_SAMPLES = ("partial", "full", "guided")
CRITIC_INPUTS = ("actor", "full_history", "history_and_state")


@dataclass(frozen=True)
class Method:
    """One way of training with (or without) the full state; see the module docstring."""

    name: str
    actor: str
    """What the actor trains on: ``partial``, ``full`` or ``guided``."""
    critic: str = "actor"
    """What the critic reads: ``actor``, ``full_history`` or ``history_and_state``."""
    summary: str = ""
    """One line for ``grl tasks``-style listings and docs."""
    teacher: bool = False
    """Whether a teacher (a ``full`` run, ``--teacher RUN``) labels the actor's states; the
    ``critic`` part of the observation is then what the teacher reads."""

    def __post_init__(self) -> None:
        if self.actor not in ACTOR_SAMPLES:
            raise ValueError(f"method {self.name}: actor must be one of {ACTOR_SAMPLES}")
        if self.critic not in CRITIC_INPUTS:
            raise ValueError(f"method {self.name}: critic must be one of {CRITIC_INPUTS}")

    @property
    def test_view(self) -> str:
        """What an evaluation episode shows the actor: the full history only for ``full``."""
        return "full" if self.actor == "full" else "partial"

    @property
    def train_view(self) -> str:
        """The history mode the training envs start in (guidance switches it later)."""
        return "full" if self.actor == "full" else "partial"

    @property
    def guided(self) -> bool:
        """Whether a ``p_full`` schedule mixes the actor's samples."""
        return self.actor == "guided"

    @property
    def asymmetric(self) -> bool:
        """Whether the critic reads more than the actor (a teacher's method: no critic)."""
        return self.critic != "actor" and not self.teacher

    @property
    def needs_full_view(self) -> bool:
        """Whether training needs the task's ``info["full_obs"]``."""
        return self.actor != "partial" or self.critic != "actor"

    @property
    def label(self) -> str:
        """The suffix of the algorithm's name in reports: COPOS-guided, PPO-asymmetric."""
        return "" if self.name in ("full", "partial") else f"-{self.name}"


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("full", "full", summary="full history for actor and critic, and at test time"),
        Method("partial", "partial", summary="partial history only (the unguided baseline)"),
        Method("guided", "guided", summary="GRL: full samples withdrawn on the p_full schedule"),
        Method(
            "asymmetric",
            "partial",
            "full_history",
            summary="asymmetric actor-critic: partial actor, full-history critic",
        ),
        Method(
            "asymmetric-unbiased",
            "partial",
            "history_and_state",
            summary="unbiased asymmetric: the critic reads the partial history and the full view",
        ),
        Method(
            "guided-asymmetric",
            "guided",
            "full_history",
            summary="GRL for the actor, a full-history critic",
        ),
        Method(
            "distill",
            "partial",
            "full_history",
            summary="DAgger: a full-state teacher (--teacher RUN) labels a partial student's states",
            teacher=True,
        ),
    )
}

REGIMES: tuple[str, ...] = tuple(METHODS)
"""Every ``--regime`` value, in report order (the thesis's three first)."""

#: the method every other one is compared with in reports ("P(method > partial)")
BASELINE_METHOD = "partial"


def get_method(name: str) -> Method:
    """The registered method ``name``; a ``ValueError`` with a suggestion otherwise."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown regime {name!r}{did_you_mean(str(name), REGIMES)}; "
            f"expected one of {', '.join(REGIMES)}"
        ) from None
