"""The unit system of a file that is not in SI: a Nastran deck or exported matrices.

A finite-element file carries bare numbers in a consistent unit system of its tool's user
(inch, pound-force and second; millimetre, tonne and second; ...). Such a body declares its
system (``units = "in-lbf-s"`` or explicit factors, ``docs/scenario-format.md``) and every
number is converted to SI here once, when the file is read, so that everything downstream
stays in SI as the scenario format prescribes.

A consistent system is fixed by three base units; with length L, force F and time T (SI per
file unit), the mass unit is F T^2 / L (Newton's second law), so that a file's K, M and
coordinates need no other factor. Rotations are radians in every system.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .fields import Reader

#: SI per unit of length, m
INCH = 0.0254
#: SI per unit of force, N (the international pound-force: 0.45359237 kg x 9.80665 m/s^2)
POUND_FORCE = 4.4482216152605


@dataclass(frozen=True)
class UnitSystem:
    """SI per file unit of length (m), force (N) and time (s).

    Attributes
    ----------
    name : str
        How the scenario gave it (``"in-lbf-s"``, ``"SI"``, or the explicit factors).
    length, force, time : float
        m, N and s per unit of the file.
    """

    name: str
    length: float
    force: float
    time: float

    @property
    def mass(self) -> float:
        """kg per file unit of mass, F T^2 / L."""
        return self.force * self.time**2 / self.length

    @property
    def stress(self) -> float:
        """Pa per file unit of stress (and of Young's and shear moduli), F / L^2."""
        return self.force / self.length**2

    @property
    def density(self) -> float:
        """kg/m^3 per file unit of density, mass / L^3."""
        return self.mass / self.length**3

    def scale_matrices(self, K: sp.spmatrix, M: sp.spmatrix, rotation: np.ndarray
                       ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """K and M of a file in SI.

        With u = S u_SI (S = 1/L for a translation DOF, 1 for a rotation), the strain and
        kinetic energies in SI are F L times the file's: ``K_SI = F L S K S`` and
        ``M_SI = F L T^2 S M S``. This gives N/m, N, N m/rad for K and kg, kg m, kg m^2 for M
        in their translation-translation, translation-rotation and rotation-rotation entries.

        Parameters
        ----------
        K, M : (n, n) in the file's units
        rotation : (n,) bool, the DOFs that are rotations
        """
        s = np.where(np.asarray(rotation, bool), 1.0, 1.0 / self.length)
        S = sp.diags(s)
        energy = self.force * self.length
        return ((energy * (S @ K @ S)).tocsr(),
                (energy * self.time**2 * (S @ M @ S)).tocsr())


#: Named systems: (length m, force N, time s) per unit.
SYSTEMS = {
    "SI": (1.0, 1.0, 1.0),
    "m-kg-s": (1.0, 1.0, 1.0),
    "mm-t-s": (1e-3, 1.0, 1.0),           # t mm / s^2 = 1 N
    "mm-kg-s": (1e-3, 1e-3, 1.0),         # kg mm / s^2 = 1 mN
    "in-lbf-s": (INCH, POUND_FORCE, 1.0),  # mass unit lbf s^2 / in = 175.1268 kg
}


def read_units(rd: Reader, t: Mapping, path: str) -> UnitSystem:
    """The ``units`` field of a body table: a name of :data:`SYSTEMS` or a table of factors
    ``{length = m, time = s}`` and one of ``force = N`` or ``mass = kg`` (SI per file unit).
    Required: a file's numbers are never assumed to be SI.
    """
    field = f"{path}.units"
    what = ("one of " + ", ".join(repr(k) for k in SYSTEMS) + ", or a table {length, time, "
            "and force or mass} of SI per file unit")
    value = t.get("units")
    if value is None:
        raise rd.fail(field, what + "; the field is missing (a file's numbers are never "
                      "taken to be SI unsaid)")
    if isinstance(value, str):
        if value not in SYSTEMS:
            raise rd.fail(field, what, value)
        return UnitSystem(value, *SYSTEMS[value])
    if not isinstance(value, Mapping):
        raise rd.fail(field, what, value)
    rd.known(value, field, ("length", "force", "mass", "time"))
    if ("force" in value) == ("mass" in value):
        raise rd.fail(field, "a table with exactly one of force (N per unit) or mass (kg per "
                      "unit), besides length and time", dict(value))
    length = rd.number(value, "length", field, positive=True, unit="m per file unit")
    time = rd.number(value, "time", field, positive=True, unit="s per file unit")
    if "force" in value:
        force = rd.number(value, "force", field, positive=True, unit="N per file unit")
    else:
        force = rd.number(value, "mass", field, positive=True,
                          unit="kg per file unit") * length / time**2
    name = f"length {length:g} m, force {force:g} N, time {time:g} s"
    if not all(math.isfinite(x) and x > 0 for x in (force * time**2 / length,)):
        raise rd.fail(field, "factors whose mass unit F T^2 / L is a finite positive number",
                      dict(value))
    return UnitSystem(name, length, force, time)
