"""libsumo's private internals that gtr2l/scenarios/sumo/native.py relies on are still there."""

from gtr2l.scenarios.sumo import native
from gtr2l.scenarios.sumo.binaries import INSTALL_HINT, load_libsumo


def test_the_pinned_libsumo_has_the_private_internals_native_uses():
    missing = native.missing_internals(load_libsumo())
    assert not missing, (
        f"libsumo no longer has {', '.join(missing)}, which gtr2l/scenarios/sumo/native.py calls for speed (the "
        f"backend falls back to the public wrappers, slower). Pin the tested version ({INSTALL_HINT}) or update "
        "native.py to the new internals"
    )


def test_bound_functions_are_the_native_ones():
    libsumo = load_libsumo()
    calls = native.LibsumoCalls.of(libsumo)
    assert calls.set_speed is libsumo._libsumo.vehicle_setSpeed
    assert calls.simulation_step is not libsumo.simulationStep  # the native step while no listener is registered
