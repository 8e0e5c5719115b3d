"""maneuver: slews of articulated flexible structures, on a modal database or at full order.

The public API, in the order a run uses it::

    scen = load_scenario(path)                   # every section of the file, validated once
    modal_db.build_database(scen, "x.db.h5")     # the modes on the [database] grid
    res = run_slew(scen, "system-modes", "x.db.h5")   # a SlewResults (res.t, res.elastic)
    ref = run_slew(scen, "exudyn")               # the same slew in the independent engine
    compare_results(res, ref)                    # max |diff| / peak, per output

A parameter study changes a loaded scenario with :func:`dataclasses.replace` (a new value,
whose structure is built anew), or builds one from a dict (:func:`parse_scenario`).
"""

from modal_db.lazy import lazy_getattr

#: The module of each public name, imported on first use (:mod:`modal_db.lazy`).
_LAZY = {"run_slew": "run", "SlewResults": "results", "read_results": "results",
         "compare_results": "results", "Slew": "slew", "slew_for": "slew",
         "SlewScenario": "scenario", "load_scenario": "scenario",
         "parse_scenario": "scenario"}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())

__all__ = ["Slew", "SlewResults", "SlewScenario", "compare_results", "load_scenario",
           "parse_scenario", "read_results", "run_slew", "slew_for"]
