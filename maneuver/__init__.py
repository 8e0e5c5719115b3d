"""maneuver: slews of articulated flexible structures, on a modal database or at full order.

The public API, in the order a run uses it::

    scen = modal_db.load_scenario(path)          # the scenario, with its [slew]
    modal_db.build_database(path, "x.db.h5")     # the modes on the [database] grid
    res = run_slew(scen, "system-modes", "x.db.h5")   # a SlewResults (res.t, res.elastic)
    ref = run_slew(scen, "exudyn")               # the same slew in the independent engine
    compare_results(res, ref)                    # max |diff| / peak, per output
"""

import importlib

#: The module of each public name, imported on first use (PEP 562), as in modal_db: the
#: command line starts without the integrators' imports.
_LAZY = {"run_slew": "run", "SlewResults": "results", "read_results": "results",
         "compare_results": "results", "Slew": "slew", "parse_slew": "slew"}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value  # once: later lookups find it without this function
    return value


__all__ = ["Slew", "SlewResults", "compare_results", "parse_slew", "read_results", "run_slew"]
