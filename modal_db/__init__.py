"""modal_db: from a scenario file to the modes of an articulated flexible structure.

The public API, in the order a computation uses it::

    scen = load_scenario(path)            # validated plain data
    st = build_structure(scen)            # meshes, attachments, pinocchio.Model
    asm = assemble(st, q)                 # sparse K(q), M(q), base frame, q in rad
    ms = system_modes(asm, count)         # elastic modes, rigid-body modes kept apart
    cm = component_modes(st, asm, body, interface, count)
"""

from .assembly import Assembly, assemble
from .components import ComponentModes, component_modes
from .errors import ModalDbError, ModelError, ScenarioError, SolverError
from .modes import ModalSet, system_modes
from .scenario import Scenario, load_scenario
from .structure import Structure, build_structure

__version__ = "0.2.0"

__all__ = [
    "Assembly", "ComponentModes", "ModalDbError", "ModalSet", "ModelError", "Scenario",
    "ScenarioError", "SolverError", "Structure", "assemble", "build_structure",
    "component_modes", "load_scenario", "system_modes", "__version__",
]
