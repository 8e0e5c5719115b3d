"""The most likely field behind a solver failure.

A singular stiffness, a mass matrix that is not positive definite, an eigen-solver that
returns no finite pairs, a residual or Sturm check that fails, an overflow: each is a symptom
whose cause is almost always one number of the scenario given in the wrong units or with a
typing slip (a modulus of 2e-15, a density of 3.75e-20, a length of 1e100). The symptom alone
tells the user nothing; this module names the number.

The rule is the one an engineer applies by eye. Every physical number of the scenario is
placed against the span its quantity has in real structures (SI units, which the scenario
format prescribes: ``docs/scenario-format.md``); the number farthest outside its span, in
decades, is the most likely cause. A symptom restricts the quantities that can cause it
(a singular stiffness cannot come from a density). Where every number is inside its span,
the quantity whose values differ most between bodies (more than ``SPREAD_DECADES``) points
at the odd one out: a body given in other units than the rest. Where neither applies, no
field is named and the symptom's own message stands.

Pure functions over the parsed TOML mapping; the command layer reads the file.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

# Spans of the physical quantities in real structures, SI. Wide on purpose: from foams to
# diamond, from a MEMS beam to a 10 km tether; a value outside is a unit or typing slip.
# quantity: (low, high, unit)
SPANS = {
    "modulus": (1e3, 1e13, "Pa"),
    "density": (1e-1, 1e5, "kg/m^3"),
    "area": (1e-12, 1e2, "m^2"),
    "second moment": (1e-24, 1e2, "m^4"),
    "length": (1e-5, 1e4, "m"),
    "mass": (1e-9, 1e9, "kg"),
    "inertia": (1e-15, 1e12, "kg m^2"),
    "joint stiffness": (1e-6, 1e12, "N m/rad"),
}

# Field name -> quantity, for the fields of [bodies], [joints], [points] and [point_masses].
QUANTITY = {
    "youngs_modulus": "modulus", "shear_modulus": "modulus",
    "density": "density",
    "area": "area",
    "iy": "second moment", "iz": "second moment", "torsion_constant": "second moment",
    "length": "length", "bay_length": "length", "width": "length", "radius": "length",
    "mass": "mass",
    "inertia": "inertia",
    "stiffness": "joint stiffness",
}

# Which quantities can cause which symptom. "stiffness": K singular (a mechanism);
# "mass": M not positive definite; "scale": K and M too far apart (no finite pairs, a failed
# residual or Sturm check, an overflow): any of them.
CAUSES = {
    "stiffness": ("modulus", "area", "second moment", "length", "joint stiffness"),
    "mass": ("density", "area", "length", "mass", "inertia"),
    "scale": tuple(SPANS),
}

SPREAD_DECADES = 6.0  # the paper's two beams differ by 2 decades in modulus and solve well


@dataclass(frozen=True)
class Suspect:
    """A field of the scenario and why it is suspected.

    Attributes
    ----------
    field : dotted path, e.g. ``bodies.B2.youngs_modulus``
    value : the number found
    expected : what a plausible value is, e.g. ``"1e3 to 1e13 Pa"``
    """

    field: str
    value: float
    expected: str


def _numbers(raw: Mapping) -> Iterator[tuple[str, str, float]]:
    """(field path, quantity, value) of every physical number of bodies, joints, points
    and point masses."""
    for section in ("bodies", "joints", "points", "point_masses"):
        tables = raw.get(section)
        if not isinstance(tables, Mapping):
            continue
        for name, t in tables.items():
            if isinstance(t, Mapping):
                yield from _walk(t, f"{section}.{name}")


def _walk(t: Mapping, path: str, depth: int = 0) -> Iterator[tuple[str, str, float]]:
    for key, v in t.items():
        p = f"{path}.{key}"
        if isinstance(v, Mapping) and depth < 2:  # a rigid body's shape
            yield from _walk(v, p, depth + 1)
        elif key in QUANTITY:
            for x in _flat(v):
                # Zero off-diagonal inertias, and zero moments of a point mass, are exact.
                if not (QUANTITY[key] == "inertia" and x == 0.0):
                    yield p, QUANTITY[key], x


def _flat(v) -> list[float]:
    if isinstance(v, bool):
        return []
    if isinstance(v, (int, float)):
        return [float(v)]
    if isinstance(v, list) and len(v) <= 9:
        return [x for row in v for x in _flat(row)] if any(isinstance(r, list) for r in v) \
            else [float(x) for x in v if isinstance(x, (int, float)) and not isinstance(x, bool)]
    return []


def _decades_outside(x: float, lo: float, hi: float) -> float:
    if not math.isfinite(x) or x <= 0.0:
        return math.inf
    d = math.log10(x)
    return max(math.log10(lo) - d, d - math.log10(hi), 0.0)


def _span_text(quantity: str) -> str:
    lo, hi, unit = SPANS[quantity]
    return f"{_e(lo)} to {_e(hi)} {unit}"


def _e(x: float) -> str:
    """1e3, 1e13, 1e-24: the exponent without sign or zeros."""
    return f"{x:.0e}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def likely_field(raw: Mapping, symptom: str) -> Suspect | None:
    """The field most likely to cause ``symptom``, or None.

    Parameters
    ----------
    raw
        The scenario as parsed from TOML (not validated further).
    symptom
        ``"stiffness"`` (singular stiffness), ``"mass"`` (mass not positive definite) or
        ``"scale"`` (anything else: no finite pairs, residual, Sturm count, overflow).
    """
    allowed = CAUSES[symptom]
    found = [(p, q, x) for p, q, x in _numbers(raw) if q in allowed]
    if not found:
        return None
    # 1. The number farthest outside the span of its quantity.
    score = [_decades_outside(x, *SPANS[q][:2]) for _, q, x in found]
    best = max(range(len(found)), key=score.__getitem__)
    if score[best] > 0.0:
        p, q, x = found[best]
        return Suspect(p, x, _span_text(q))
    # 2. The odd one out of a quantity whose values differ by more than SPREAD_DECADES.
    worst, spread = None, SPREAD_DECADES
    for q in allowed:
        logs = sorted((math.log10(x), p, x) for p, qq, x in found if qq == q)
        if len(logs) >= 2 and logs[-1][0] - logs[0][0] > spread:
            spread = logs[-1][0] - logs[0][0]
            median = logs[len(logs) // 2][0] if len(logs) > 2 else \
                sum(math.log10(v) for v in SPANS[q][:2]) / 2
            worst = max((logs[0], logs[-1]), key=lambda e: abs(e[0] - median)), q
    if worst is None:
        return None
    (_, p, x), q = worst
    return Suspect(p, x, f"the same units as the other bodies' {q} values")
