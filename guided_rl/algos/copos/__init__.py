"""COPOS: COmpatible POlicy Search (the algorithm step by step: ``docs/copos_reference.md``).

``COPOS`` is an sb3-contrib ``TRPO`` subclass with the COPOS step; ``CompatiblePolicy`` (alias
``MlpPolicy``) is its softmax / natural-parameter Gaussian actor with a separate critic.
"""

from guided_rl.algos.copos.copos import COPOS, MODES
from guided_rl.algos.copos.policies import CompatiblePolicy, MlpPolicy

__all__ = ["COPOS", "MODES", "CompatiblePolicy", "MlpPolicy"]
