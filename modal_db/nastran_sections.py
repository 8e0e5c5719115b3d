"""Sections of Nastran's beam library (PBARL and PBEAML, GROUP = "MSCBML0") from their
dimensions: area, second moments, torsion constant and the transverse shear factors.

Nastran derives an equivalent PBAR (PBEAM) from a PBARL (PBEAML), shear flexibility factors
included (MSC Nastran Quick Reference Guide, PBARL, Remarks 7 and 8; PBEAML, Remarks 7 and
8). It has two ways to compute them (QRG, MDLPRM, TWBRBML): the beam library equations
(TWBRBML = 1, and what earlier releases did) and a finite element solution of the section
(TWBRBML = 0, the default of recent releases; QRG, PBARL, Remark 10). The factors here are
the beam library equations':

========  =========================================  ==========================================
type      A, I1 = I2, J (DIM1 = r or ro, DIM2 = ri)  K1 = K2
========  =========================================  ==========================================
ROD       pi r^2, pi r^4 / 4, pi r^4 / 2             0.9 (MSC Nastran 2005 r2 prints it in
                                                     the PBAR it derives from a PBARL ROD,
                                                     and its run is reproduced with it:
                                                     tests/test_nastran.py)
TUBE      pi (ro^2 - ri^2), pi (ro^4 - ri^4) / 4,    0.5 (the thin-walled rule: the walls that
          pi (ro^4 - ri^4) / 2                       carry the shear over the area, as an
                                                     independent reimplementation of the
                                                     library states it; not in the QRG, not
                                                     compared with a Nastran run here)
========  =========================================  ==========================================

(A, I and J: Young & Budynas, Roark's Formulas for Stress and Strain, 7th ed., Table A.1 and
Table 10.7.) The other types of the library (BAR, BOX, I, CHAN, T, L, ...) are refused: their
torsion constants and shear factors are Nastran's own thin-walled formulas, which are not
published in the Quick Reference Guide, and the orientation of the unsymmetric ones is not
checked here; give their properties on a PBAR or PBEAM (with K1, K2).

This module knows nothing of decks, files or units: it maps a type and its dimensions to
numbers, or raises :class:`SectionError` naming the field that is wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The PBARL and PBEAML types computed here, with their beam-library shear factor.
SHEAR_FACTORS = {"ROD": 0.9, "TUBE": 0.5}


class SectionError(ValueError):
    """A section that cannot be computed: ``expected`` names the field and what it must be,
    ``got`` what the card gave."""

    def __init__(self, expected: str, got) -> None:
        super().__init__(expected)
        self.expected = expected
        self.got = got


@dataclass(frozen=True)
class LibrarySection:
    """A beam library section in the deck's units.

    Attributes
    ----------
    A : area, length^2
    I1, I2 : second moments of area for bending in planes 1 (element x-y) and 2 (x-z),
        length^4
    J : torsion constant, length^4
    K1, K2 : transverse shear factors of planes 1 and 2 (shear area K A)
    """

    A: float
    I1: float
    I2: float
    J: float
    K1: float
    K2: float


def library_section(beam_type: str, dims) -> LibrarySection:
    """The section of a PBARL or PBEAML station of type ``beam_type`` with dimensions
    ``dims`` (DIM1, DIM2, ...), see the module docstring.

    Raises
    ------
    SectionError
        A type not computed here, or dimensions that are not a section of the type.
    """
    d = [float(x) for x in dims]
    if beam_type not in SHEAR_FACTORS:
        raise SectionError("TYPE ROD or TUBE (the sections whose torsion constant and shear "
                           "factors are known here; give a PBAR or PBEAM with K1, K2 for "
                           "others)", beam_type)
    if beam_type == "ROD" and (len(d) < 1 or not d[0] > 0):
        raise SectionError("DIM1: a positive radius", d)
    if beam_type == "TUBE" and (len(d) < 2 or not d[0] > d[1] > 0):
        # DIMi > 0 (QRG, PBARL, DIMi): a TUBE has a hole; a solid one is a ROD, and its
        # shear factor differs.
        raise SectionError("DIM1 > DIM2 > 0: outer and inner radius", d)
    ro, ri = d[0], (d[1] if beam_type == "TUBE" else 0.0)
    inertia = math.pi * (ro**4 - ri**4) / 4.0
    k = SHEAR_FACTORS[beam_type]
    return LibrarySection(A=math.pi * (ro**2 - ri**2), I1=inertia, I2=inertia,
                          J=2.0 * inertia, K1=k, K2=k)
