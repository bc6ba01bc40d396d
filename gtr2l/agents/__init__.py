"""The learning agents: `make_agent` builds one for a scenario, `load_agent` reads a saved checkpoint.

Every agent exposes ``act(obs, deterministic=False) -> np.ndarray`` (a normalised action in [-1, 1]^act_dim)
and ``save(path)``; GTR2L agents also ``world_model``, ``barrier`` and ``shielded_act(obs) -> (action, info)``.
IDM, the rule-based baseline, lives in `gtr2l.agents.idm` and needs no checkpoint.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from gtr2l.errors import UserError
from gtr2l.scenarios.spec import ScenarioSpec

# method name -> (module, agent class)
METHODS: dict[str, tuple[str, str]] = {
    "gtr2l": ("gtr2l.agents.gtr2l", "GTR2LAgent"),
    "sac": ("gtr2l.agents.sac", "SACAgent"),
    "sac-lag": ("gtr2l.agents.sac_lag", "SACLagAgent"),
    "smbpo": ("gtr2l.agents.smbpo", "SMBPOAgent"),
    "fni-rl": ("gtr2l.agents.fni_rl", "FNIRLAgent"),
}


def agent_class(method: str):
    if method not in METHODS:
        raise UserError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
    module, name = METHODS[method]
    return getattr(importlib.import_module(module), name)


def make_agent(method: str, spec: ScenarioSpec, overrides: dict[str, Any] | None = None, seed: int = 0):
    """A fresh agent of `method` for scenario `spec`; `overrides` sets config fields by name."""
    from gtr2l.agents.sac import config_from_dict

    cls = agent_class(method)
    try:
        config = config_from_dict(cls.Config, {}, overrides)
        return cls(spec.obs_dim, spec.act_dim, config, seed=seed, spec=spec)
    except (KeyError, TypeError, ValueError) as err:
        raise UserError(f"bad config for method {method!r}: {err.args[0] if err.args else err}") from None


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint dict at `path`, loaded with weights_only=True; anything else -> UserError."""
    from gtr2l.agents.sac import CHECKPOINT_FORMAT
    from gtr2l.checkpoints import read_marked_checkpoint

    fix = f"pass a {CHECKPOINT_FORMAT} checkpoint written by `main.py train` or agent.save() (e.g. gtr2l/pretrained/<scenario>.pt)"
    state = read_marked_checkpoint(path, CHECKPOINT_FORMAT, "an agent checkpoint", fix)
    if state.get("method") not in METHODS:
        raise UserError(
            f"{path}: unknown method {state.get('method')!r} in checkpoint; expected one of {', '.join(METHODS)}"
        )
    return state


def load_agent(path: str | Path, spec: ScenarioSpec | None = None):
    """Rebuild the agent saved at `path` (its scenario from the registry unless `spec` is given)."""
    from gtr2l.agents.sac import config_from_dict
    from gtr2l.scenarios.errors import ScenarioError
    from gtr2l.scenarios.registry import get_spec

    state = read_checkpoint(path)
    cls = agent_class(state["method"])
    if spec is None and state.get("scenario") is not None:
        try:
            spec = get_spec(state["scenario"])
        except ScenarioError as err:
            raise UserError(f"{path}: {err}") from None
    try:
        config = config_from_dict(cls.Config, state["config"])
        agent = cls(int(state["obs_dim"]), int(state["act_dim"]), config, spec=spec)
        agent.load_state_dict(state)
    except (KeyError, ValueError, RuntimeError, TypeError) as err:
        raise UserError(f"{path}: checkpoint does not match a {state['method']} agent ({err})") from None
    return agent
