"""maneuver: slews of articulated flexible structures, on a modal database or at full order.

The public API, in the order a run uses it::

    scen = modal_db.load_scenario(path)          # the scenario, with its [slew]
    modal_db.build_database(path, "x.db.h5")     # the modes on the [database] grid
    res = run_slew(scen, "system-modes", "x.db.h5")   # a SlewResults (res.t, res.elastic)
    ref = run_slew(scen, "exudyn")               # the same slew in the independent engine
    compare_results(res, ref)                    # max |diff| / peak, per output
"""

from modal_db.lazy import lazy_getattr

#: The module of each public name, imported on first use (:mod:`modal_db.lazy`).
_LAZY = {"run_slew": "run", "SlewResults": "results", "read_results": "results",
         "compare_results": "results", "Slew": "slew", "parse_slew": "slew"}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())

__all__ = ["Slew", "SlewResults", "compare_results", "parse_slew", "read_results", "run_slew"]
