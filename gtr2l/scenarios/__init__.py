"""Scenarios: the Frame, observation, reward/cost, the shared gymnasium environment and the registry."""

from gtr2l.scenarios.registry import SCENARIOS, ScenarioError, get_spec, make_env, register_all

register_all()

__all__ = ["SCENARIOS", "ScenarioError", "get_spec", "make_env", "register_all"]
