"""Finding the SUMO installation (the `eclipse-sumo` wheel) and libsumo, with one clear message when absent."""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType

from gtr2l.errors import UserError

INSTALL_HINT = "install it with: pip install eclipse-sumo==1.28.0 libsumo==1.28.0 sumolib==1.28.0"


def sumo_home() -> Path:
    """SUMO_HOME of the `eclipse-sumo` wheel, also exported to os.environ (libsumo and sumolib read it)."""
    try:
        import sumo  # the eclipse-sumo wheel
    except ImportError as err:
        raise UserError(f"SUMO is not installed (python package 'sumo' missing); {INSTALL_HINT}") from err
    home = Path(sumo.SUMO_HOME)
    os.environ["SUMO_HOME"] = str(home)
    return home


def sumo_binary(name: str) -> Path:
    """Path of a SUMO executable (netconvert, sumo, ...) shipped by the wheel."""
    path = sumo_home() / "bin" / name
    if not path.is_file() or not os.access(path, os.X_OK):
        raise UserError(f"SUMO's {name} not found at {path}; {INSTALL_HINT}")
    return path


def load_libsumo() -> ModuleType:
    """The libsumo module (SUMO as a library, one simulation per process)."""
    sumo_home()
    try:
        import libsumo
    except ImportError as err:
        raise UserError(f"libsumo is not installed ({err}); {INSTALL_HINT}") from err
    return libsumo
