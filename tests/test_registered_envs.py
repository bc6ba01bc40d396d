"""gymnasium's `check_env` over every registered `gtr2l/*` id (as highway-env's tests/envs/test_gym.py does):
a scenario is tested by being registered, with nothing to add here."""

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

from gtr2l.scenarios import SCENARIOS, register_all

register_all()
ENV_IDS = sorted(env_id for env_id in gym.registry if env_id.startswith("gtr2l/"))


def test_every_scenario_is_registered():
    assert ENV_IDS == sorted(spec.env_id for spec in SCENARIOS.values())


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()
