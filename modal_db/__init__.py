"""modal_db: from a scenario file to the modes of an articulated flexible structure.

The public API, in the order a computation uses it::

    scen = load_scenario(path)            # validated plain data
    st = build_structure(scen)            # meshes, attachments, pinocchio.Model
    asm = assemble(st, q)                 # sparse K(q), M(q), base frame, q in rad
    ms = system_modes(asm, count)         # elastic modes, rigid-body modes kept apart
    cm = component_modes(st, asm, body, interface, count)
    build_database(path, "x.db.h5")       # the modes on the [database] grid, to a file
    db = open_database("x.db.h5", scen)   # a Database: interpolate, export, run slews on it
"""

from .errors import ModalDbError, ModelError, ScenarioError, SolverError
from .lazy import lazy_getattr

__version__ = "0.2.0"

#: The module of each public name, imported on first use (PEP 562): the command lines start
#: without the solver's imports (a second on two cores), so that a Ctrl-C while they run
#: is the command's one line ("interrupted", exit 130), not a traceback.
_LAZY = {"Assembly": "assembly", "assemble": "assembly", "ComponentModes": "components",
         "component_modes": "components", "ModalSet": "modes", "system_modes": "modes",
         "Scenario": "scenario", "load_scenario": "scenario", "Structure": "structure",
         "build_structure": "structure", "parse_scenario": "scenario",
         "build_database": "build", "open_database": "database", "Database": "database"}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())

__all__ = [
    "Assembly", "ComponentModes", "Database", "ModalDbError", "ModalSet", "ModelError",
    "Scenario", "ScenarioError", "SolverError", "Structure", "assemble", "build_database",
    "build_structure", "component_modes", "load_scenario", "open_database", "parse_scenario",
    "system_modes", "__version__",
]
