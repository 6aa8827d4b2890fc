"""Wrappers: partial views for any env, and the history of frames."""

from guided_rl.wrappers.history import HistoryObservation

__all__ = ["HistoryObservation", "MaskedObservation", "FunctionObservation", "NoisyObservation"]


def __getattr__(name):
    if name in (
        "MaskedObservation",
        "FunctionObservation",
        "NoisyObservation",
        "PartialObservation",
    ):
        from guided_rl.wrappers import partial

        return getattr(partial, name)
    raise AttributeError(name)
