"""Action sources for the app: keyboard, USB wheel, CAN wheel rig, a trained agent, IDM, the reference driver
(see drivers/base.py).

`make_driver(name, spec, **options)` builds one by name; an unknown name or a missing device is a UserError
naming the valid choices or the fix. Device modules are imported only when chosen.
"""

from __future__ import annotations

from typing import Any

from drivers.base import Driver, DriverOutput, DriverStatus
from gtr2l.errors import UserError
from gtr2l.scenarios.spec import ScenarioSpec

# name -> (module, class, one-line help)
DRIVERS: dict[str, tuple[str, str, str]] = {
    "keyboard": ("drivers.keyboard", "KeyboardDriver", "arrows/WASD: accelerate, brake, lane change"),
    "wheel": ("drivers.wheel", "WheelDriver", "USB steering wheel + pedals (pygame joystick, TOML calibration)"),
    "can": ("drivers.can_wheel", "CanWheelDriver", "CAN-bus wheel rig (python-can + DBC via cantools)"),
    "agent": ("drivers.agent", "AgentDriver", "a trained agent checkpoint, with the risk shield"),
    "idm": ("drivers.agent", "IDMDriverAdapter", "the rule-based IDM baseline"),
    "reference": ("drivers.agent", "ReferenceDriverAdapter", "the ground-truth gap-acceptance driver (feasibility)"),
}


def make_driver(name: str, spec: ScenarioSpec, **options: Any) -> Driver:
    """The driver called `name` for scenario `spec`; `options` go to its constructor (None values dropped)."""
    if name not in DRIVERS:
        raise UserError(f"unknown driver {name!r}; choose one of: {', '.join(DRIVERS)}")
    import importlib
    import inspect

    module, cls, _ = DRIVERS[name]
    driver_cls = getattr(importlib.import_module(module), cls)
    options = {k: v for k, v in options.items() if v is not None}
    params = inspect.signature(driver_cls).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        unknown = sorted(set(options) - set(params))
        if unknown:
            valid = ", ".join(p for p in params if p != "spec")
            raise UserError(f"the {name} driver has no option(s) {', '.join(unknown)}; valid: {valid}")
    return driver_cls(spec, **options)


__all__ = ["DRIVERS", "Driver", "DriverOutput", "DriverStatus", "make_driver"]
