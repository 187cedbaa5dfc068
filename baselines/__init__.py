"""Baseline policies: the policy protocol, the rule-based star and line formations, the
decentralised executor for any target tree, the switching rule (star, then path or back), the
floor rule (star until the λ2 floor), the signal rule (toward a λ2 goal), the centralised Prüfer
planner, and the trivial random and no-op policies.

Every policy has ``name``, ``centralised``, ``reset(seed=None)`` and
``act(observations) -> {agent: action}``; see :mod:`baselines.base` and ``docs/baselines.md``.
"""

from baselines.base import DecentralisedPolicy, LocalView, Policy
from baselines.floor import FloorPolicy
from baselines.line import LinePolicy
from baselines.planner import PlannerPolicy
from baselines.signal import SignalPolicy
from baselines.simple import NoOpPolicy, RandomPolicy
from baselines.star import StarPolicy
from baselines.switch import SwitchPolicy
from baselines.tree import TreePolicy

__all__ = [
    "DecentralisedPolicy",
    "FloorPolicy",
    "LinePolicy",
    "LocalView",
    "NoOpPolicy",
    "PlannerPolicy",
    "Policy",
    "RandomPolicy",
    "SignalPolicy",
    "StarPolicy",
    "SwitchPolicy",
    "TreePolicy",
]
