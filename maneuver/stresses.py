"""Stresses from section forces: the ``[stresses]`` section of a scenario.

::

    [stresses]
    recovery = "mode-acceleration"   # or "mode-displacement" (maneuver.section_loads)

    [stresses.B2]
    shape = "tube"                   # "round", "tube", "rectangle" or "general"
    outer_diameter = 0.1             # m ("round": diameter; "rectangle": width, height;
    allowable_stress = 2.5e8         #  "general": section_modulus_y, _z, torsion_modulus)

For every element end (section forces N, V_y, V_z, T, M_y, M_z in element axes, SI), with
the body's own A, I_y, I_z and J (those of its stiffness):

* normal stress at the extreme fibre, sigma = |N| / A + (bending part), the bending part
  being c sqrt((M_y / I_y)^2 + (M_z / I_z)^2) on a circle of radius c ("round", "tube": the
  largest of M_y z / I_y - M_z y / I_z over the circle), |M_y| h / (2 I_y) + |M_z| b / (2 I_z)
  at a corner of a b x h rectangle (b along the section's y), and |M_y| / W_y + |M_z| / W_z
  for a general section of given section moduli W = I / c (exact where the two extreme
  fibres meet at a corner, as in rectangles and I sections; conservative otherwise);
* torsional shear stress, tau = |T| c / J on a circle (Saint-Venant), Roark's solid
  rectangle (Young & Budynas, Roark's Formulas for Stress and Strain, 7th ed., Table 10.7,
  case 4: tau = 3 T / (8 a b^2) (1 + 0.6095 b/a + 0.8865 (b/a)^2 - 1.8023 (b/a)^3 + 0.9100
  (b/a)^4), a >= b the half sides) and |T| / W_t given;
* von Mises, sqrt(sigma^2 + 3 tau^2), the two maxima taken together (on a circle they are
  at the same fibre; on a rectangle the torsional maximum is mid-side, so this is an upper
  bound). Transverse shear stress (V / A and its distribution) is left out: it vanishes at
  the extreme fibres, where the bending stress is largest.

The margin of safety is allowable / peak von Mises - 1.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from modal_db.fields import Reader
from modal_db.scenario import BeamSpec, LatticeSpec

from .section_loads import RECOVERIES, BodySections

SHAPES = {"round": ("diameter",), "tube": ("outer_diameter",), "rectangle": ("width", "height"),
          "general": ("section_modulus_y", "section_modulus_z", "torsion_modulus")}
#: The quantities of the ``stress`` output, last axis.
STRESS_PARTS = ("normal", "torsion", "von_mises")


@dataclass(frozen=True)
class SectionShape:
    """A body's section for stresses: ``shape`` (:data:`SHAPES`), its dimensions (m, or
    m^3 for moduli) in ``dims``, the body's A (m^2), I_y, I_z, J (m^4), and the allowable
    stress (Pa) or None."""

    body: str
    shape: str
    dims: Mapping[str, float]
    A: float
    Iy: float
    Iz: float
    J: float
    allowable: float | None = None


@dataclass(frozen=True)
class StressSpec:
    """``[stresses]``: the recovery (None: the best the database allows), the bodies'
    sections, and whether the section is there at all (the full-order references then
    write section forces too)."""

    recovery: str | None
    bodies: Mapping[str, SectionShape]
    given: bool = False


def parse_stresses(rd: Reader, t, scen) -> StressSpec:
    """Validate ``[stresses]`` (absent: no stresses, the default recovery).

    Parameters
    ----------
    rd
        The scenario file's reader.
    t
        The ``[stresses]`` table as read, or None.
    scen
        The scenario's structure, validated (its bodies and their sections).

    Raises
    ------
    ScenarioError
        A body that is not a beam or lattice, an unknown shape, a missing or non-positive
        dimension, an allowable stress <= 0 or not finite.
    """
    given = t is not None
    t = {} if t is None else t
    if not isinstance(t, Mapping):
        raise rd.fail("stresses", "a table", t)
    names = [b.name for b in scen.bodies]
    rd.known(t, "stresses", ("recovery",) + tuple(names))
    recovery = rd.string(t, "recovery", "stresses", default=None, choices=RECOVERIES) \
        if "recovery" in t else None
    bodies = {}
    for b in scen.bodies:
        if b.name not in t:
            continue
        p = f"stresses.{b.name}"
        sub = rd.table(t, b.name, "stresses")
        if not isinstance(b, (BeamSpec, LatticeSpec)):
            raise rd.fail(p, "the section of a beam or lattice body (the stresses need its "
                          "area and second moments)", type(b).__name__)
        shape = rd.string(sub, "shape", p, choices=tuple(SHAPES))
        rd.known(sub, p, ("shape", "allowable_stress") + SHAPES[shape])
        unit = "m^3" if shape == "general" else "m"
        dims = {k: rd.number(sub, k, p, positive=True, unit=unit) for k in SHAPES[shape]}
        allowable = rd.number(sub, "allowable_stress", p, positive=True, unit="Pa") \
            if "allowable_stress" in sub else None
        s = b.section
        bodies[b.name] = SectionShape(b.name, shape, dims, s.A, s.Iy, s.Iz, s.J, allowable)
    return StressSpec(recovery, bodies, given)


def _roark_rectangle(b: float, h: float) -> float:
    """tau_max / T of a solid b x h rectangle, 1/m^3 (Roark, Table 10.7, case 4)."""
    a, c = max(b, h) / 2.0, min(b, h) / 2.0
    r = c / a
    return 3.0 / (8.0 * a * c * c) * (1 + 0.6095 * r + 0.8865 * r**2 - 1.8023 * r**3
                                      + 0.9100 * r**4)


def stresses(sec: SectionShape, forces: np.ndarray) -> np.ndarray:
    """Normal, torsional shear and von Mises stress of section forces (..., 6) (N, V_y,
    V_z, T, M_y, M_z; N, N m), shape (..., 3), Pa (module docstring)."""
    N, T, My, Mz = forces[..., 0], forces[..., 3], forces[..., 4], forces[..., 5]
    d = sec.dims
    axial = np.abs(N) / sec.A
    if sec.shape in ("round", "tube"):
        c = 0.5 * (d["diameter"] if sec.shape == "round" else d["outer_diameter"])
        bend = c * np.hypot(My / sec.Iy, Mz / sec.Iz)
        tau = np.abs(T) * c / sec.J
    elif sec.shape == "rectangle":
        bend = (np.abs(My) * d["height"] / (2 * sec.Iy)
                + np.abs(Mz) * d["width"] / (2 * sec.Iz))
        tau = np.abs(T) * _roark_rectangle(d["width"], d["height"])
    else:
        bend = np.abs(My) / d["section_modulus_y"] + np.abs(Mz) / d["section_modulus_z"]
        tau = np.abs(T) / d["torsion_modulus"]
    sigma = axial + bend
    return np.stack([sigma, tau, np.sqrt(sigma**2 + 3.0 * tau**2)], axis=-1)


def with_stresses(sections: Mapping[str, BodySections], spec: StressSpec
                  ) -> dict[str, BodySections]:
    """The bodies' section forces with the stresses of those ``spec`` names."""
    out = dict(sections)
    for body, sec in spec.bodies.items():
        if body in out:
            out[body] = replace(out[body], stress=stresses(sec, out[body].forces),
                                allowable=sec.allowable)
    return out
