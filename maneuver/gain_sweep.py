"""A controller-gain sweep: one torque-driven slew run at each value of one law parameter.

``[sweep.gains]`` names a joint driven by a ``"pd"`` or ``"pid"`` law (``[control.joints.
<joint>]``) and one parameter to vary, ``kp``, ``kd``, ``ki`` or ``scale`` (a factor on all
three of the file's gains), as a list or ``{from, to, count, spacing}``. Each value is a
scenario of its own, the file's with that one number changed, run by
:func:`maneuver.run.run_slew`, the path ``maneuver run`` takes, on the one database the sweep
opens (or builds) first. A value whose loop diverges (:class:`maneuver.driven.LoopDiverged`)
is a row marked diverged, its measures NaN, not the end of the sweep.

What is measured, per value (``docs/slews-and-sweeps.md``), with e(t) = q_r(t) - q(t) the
joint's tracking error, T the end of its reference motion, Delta = q_r(T) - q_r(0) the slew
and the window [T, t_end] the ``[slew]``'s free time after it:

* ``settling``: t_s - T, t_s the last instant of the window where |e| > ``band`` |Delta|
  (linear between the samples on either side of the crossing); 0 if |e| stays in the band
  over the window; NaN if it is still outside at the window's end (not settled);
* ``overshoot``: max over the run of sign(Delta) (q - q_r(T)) / |Delta|, at least 0;
* ``tracking``: max |e| over the run, rad; ``torque``: max |tau| of the law's applied
  torque, N m;
* per named point, as a sweep of durations measures it (:func:`maneuver.sweep.measure`):
  ``peak``, ``residual`` (max |u_P| over the window) and, with ``[sweep] band`` (m),
  ``point_settling``; and ``growth`` (1/s), the least-squares slope of ln |u_P| at its
  local maxima over the window's second half: negative where the vibration decays,
  positive where the loop feeds it (the transition of a control-structure interaction);
* ``rate_ratio``: the validity monitor's largest rate ratio.

This module reads scenarios and runs slews; it prints nothing and writes no file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from modal_db.errors import ScenarioError
from modal_db.fields import Reader
from modal_db.scenario import Scenario

from .control import parse_control
from .driven import LoopDiverged
from .slew import slew_section
from .sweep import measure

GAINS = ("kp", "kd", "ki", "scale")
UNITS = {"kp": "N m/rad", "kd": "N m s/rad", "ki": "N m/(rad s)", "scale": ""}
MAX_GAINS = 1000
#: The default settling band, a fraction of the slew: the textbook 2 % criterion.
BAND = 0.02


@dataclass(frozen=True)
class GainSpec:
    """``[sweep.gains]``: the joint, the parameter varied (one of :data:`GAINS`), its values
    (N m/rad, N m s/rad, N m/(rad s) or a factor), the tracking band (a fraction of the
    slew), and of ``[sweep]`` the points measured and their band (m, or None)."""

    joint: str
    gain: str
    values: tuple[float, ...]
    band: float
    points: tuple[str, ...]
    point_band: float | None
    #: The ``[control]`` of each value (validated as the run reads it), in ``values`` order.
    controls: tuple = ()


@dataclass(frozen=True)
class GainResult:
    """One row per value (m rows): ``values`` (m,); ``diverged`` (m,) bool and ``reason``
    (m,) its one line ("" where it did not); ``settling`` (m,) s, ``overshoot`` (m,)
    fraction of the slew, ``tracking`` (m,) rad, ``torque`` (m,) N m of the swept joint;
    ``peak``, ``residual`` (m, npts) m, ``point_settling`` (m, npts) s, ``growth`` (m, npts)
    1/s; ``rate_ratio`` (m,); the spec, the scenario's file, the end of the reference T (s)
    and the slew Delta (rad)."""

    spec: GainSpec
    values: np.ndarray
    diverged: np.ndarray
    reason: tuple[str, ...]
    settling: np.ndarray
    overshoot: np.ndarray
    tracking: np.ndarray
    torque: np.ndarray
    peak: np.ndarray
    residual: np.ndarray
    point_settling: np.ndarray
    growth: np.ndarray
    rate_ratio: np.ndarray
    source: str
    motion_end: float
    slew_angle: float


def has_gains(t) -> bool:
    """Whether a ``[sweep]`` table as read sweeps a gain (``[sweep.gains]``).

    Parameters
    ----------
    t
        The ``[sweep]`` table as read, or None.
    """
    return isinstance(t, Mapping) and "gains" in t


def _values(rd: Reader, g: Mapping, key: str, positive: bool) -> tuple[float, ...]:
    """A list of values, or ``{from, to, count, spacing}`` (as ``[sweep] durations``)."""
    p = f"sweep.gains.{key}"
    unit = UNITS[key] or "a factor"
    v = g[key]
    if isinstance(v, Mapping):
        rd.known(v, p, ("from", "to", "count", "spacing"))
        spacing = rd.string(v, "spacing", p, default="linear", choices=("linear", "log"))
        lo = rd.number(v, "from", p, positive=positive or spacing == "log",
                       nonnegative=True, unit=unit)
        hi = rd.number(v, "to", p, positive=positive or spacing == "log", nonnegative=True,
                       unit=unit)
        n = rd.integer(v, "count", p, minimum=1, maximum=MAX_GAINS)
        if hi < lo:
            raise rd.fail(f"{p}.to", f"a value >= from ({lo:g})", hi)
        return tuple(float(x) for x in (np.geomspace(lo, hi, n) if spacing == "log"
                                        else np.linspace(lo, hi, n)))
    what = f"a list of 1 to {MAX_GAINS:,} " + ("positive" if positive else "non-negative") \
        + f" numbers ({unit}), or {{from, to, count, spacing}}"
    if (not isinstance(v, list) or not 1 <= len(v) <= MAX_GAINS or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
            or x < 0 or (positive and x == 0) for x in v)):
        raise rd.fail(p, what, v)
    return tuple(float(x) for x in v)


def parse_gains(rd: Reader, t: Mapping, scen: Scenario, slew, control, control_t) -> GainSpec:
    """Validate ``[sweep]`` with ``[sweep.gains]`` (module docstring) against the slew and
    ``[control]``, and each value's law as the run will read it.

    Parameters
    ----------
    rd
        The scenario file's reader.
    t
        The ``[sweep]`` table as read.
    scen
        The scenario's structure, validated (its points and joints).
    slew
        Its ``[slew]`` (:func:`maneuver.slew.parse_slew`): the swept joint's reference.
    control
        Its ``[control]`` (:func:`maneuver.control.parse_control`), None: no driven joint.
    control_t
        The ``[control]`` table as read: each value's law is read from a copy of it.
    """
    for key in ("durations", "profiles", "settle", "load_scale"):
        if key in t:
            raise rd.fail(f"sweep.{key}", "no durations, profiles, settle or load_scale "
                          "with [sweep.gains] (a gain sweep runs the [slew] as it is)", t[key])
    rd.known(t, "sweep", ("gains", "band", "points"))
    g = rd.table(t, "gains", "sweep")
    rd.known(g, "sweep.gains", ("joint",) + GAINS + ("band",))
    laws = {w.joint: w for w in (control.laws if control is not None else ())
            if w.law in ("pd", "pid")}
    joint = rd.string(g, "joint", "sweep.gains")
    if joint not in laws:
        raise rd.fail("sweep.gains.joint", "a joint driven by law = \"pd\" or \"pid\" "
                      "([control.joints.<joint>]): " + (", ".join(laws) or "none"), joint)
    given = [k for k in GAINS if k in g]
    if len(given) != 1:
        raise rd.fail("sweep.gains", "exactly one of kp, kd, ki, scale to vary", given)
    gain = given[0]
    if gain == "ki" and laws[joint].law != "pid":
        raise rd.fail("sweep.gains.ki", f"law = \"pid\" for {joint} (its law has no ki)",
                      laws[joint].law)
    values = _values(rd, g, gain, positive=gain in ("kp", "scale"))
    band = rd.number(g, "band", "sweep.gains", default=BAND, positive=True,
                     unit="a fraction of the slew")
    if band >= 1:
        raise rd.fail("sweep.gains.band", "a fraction of the slew in (0, 1), e.g. 0.02", band)
    script = next(s for s in slew.scripts if s.joint == joint)
    T = script.end_time
    q = script.evaluate(np.array([0.0, T]))[0]
    if T <= 0 or q[1] == q[0]:
        raise rd.fail(f"slew.joints.{joint}", "a scripted move as the reference (the band "
                      "and the overshoot are fractions of it)", "no motion")
    if slew.duration <= T:
        raise rd.fail("slew.duration", f"a [slew] longer than {joint}'s reference "
                      f"({T:g} s): the settling is measured after it", slew.duration)
    names = [p.name for p in scen.points]
    points = t.get("points", names)
    if not isinstance(points, list) or any(p not in names for p in points):
        raise rd.fail("sweep.points", "names of [points.<name>] tables: " + ", ".join(names),
                      points)
    point_band = rd.number(t, "band", "sweep", positive=True, unit="m") if "band" in t \
        else None
    controls = []
    for v in values:
        try:
            controls.append(parse_control(rd, gain_table(control_t, joint, gain, v), scen,
                                          slew))
        except ScenarioError as exc:
            raise ScenarioError(scen.path, f"sweep.gains.{gain}", f"values the law takes "
                                f"({exc.expected})", v) from None
    return GainSpec(joint, gain, values, band, tuple(points), point_band, tuple(controls))


def gain_table(control_t: Mapping, joint: str, gain: str, value: float) -> dict:
    """A copy of the ``[control]`` table with ``joint``'s ``gain`` set to ``value``
    (``scale``: the file's kp, kd and ki times it)."""
    control = dict(control_t)
    joints = dict(control["joints"])
    law = dict(joints[joint])
    if gain == "scale":
        for k in ("kp", "kd", "ki"):
            if k in law:
                law[k] = float(law[k]) * value
    else:
        law[gain] = value
    joints[joint] = law
    control["joints"] = joints
    return control


def with_gain(scen, spec: GainSpec, value: float):
    """The scenario with the swept parameter of ``spec.joint``'s law set to ``value``
    (``scale``: the file's kp, kd and ki times it); its ``[sweep]`` removed.

    Parameters
    ----------
    scen
        The scenario, read by :func:`maneuver.scenario.load_scenario`.
    spec
        Its ``[sweep.gains]``.
    value
        One of ``spec.values``.
    """
    return replace(scen, control=spec.controls[spec.values.index(value)], sweep=None)


@dataclass(frozen=True)
class GainSweep:
    """What a gain sweep works on: the scenario, ``[sweep.gains]`` and the database's
    path (opened or built once by :func:`prepare_gains`)."""

    scen: Scenario
    spec: GainSpec
    db_path: str


def prepare_gains(scen, db_path: str | None = None, log=None) -> GainSweep:
    """Open, complete or build the database once (as ``maneuver run`` would), for the
    scenario's gain sweep (every value's law validated when the file was read).

    Parameters
    ----------
    scen
        The scenario with ``[sweep.gains]``, read by :func:`maneuver.scenario.load_scenario`.
    db_path
        The database; None: the cache beside the scenario.
    log
        Called with each progress line, or None.
    """
    from .database_cache import resolve_database

    slew_section(scen)  # a file without [slew] is refused before any work
    db, how = resolve_database(scen, db_path, log or (lambda m: None),
                               structure=scen.structure)
    if log:
        log(how)
    return GainSweep(scen, scen.sweep, str(db.path))


def run_gains(sw: GainSweep, on_row=None) -> GainResult:
    """Each value run by :func:`maneuver.run.run_slew` and measured (module docstring);
    ``on_row(i, value, row)`` after each (progress), ``row`` a dict of its measures."""
    from .run import run_slew

    spec = sw.spec
    rows = []
    for i, v in enumerate(spec.values):
        try:
            r = run_slew(with_gain(sw.scen, spec, v), "system-modes", db_path=sw.db_path,
                         fps=None)
        except LoopDiverged as exc:
            row = _diverged(spec, str(exc))
        else:
            row = measure_gain(r, spec)
        rows.append(row)
        if on_row is not None:
            on_row(i, v, row)
    first = next(r for r in rows if not r["diverged"]) if not all(
        r["diverged"] for r in rows) else rows[0]
    col = {k: np.array([r[k] for r in rows]) for k in rows[0] if k != "reason"}
    return GainResult(spec, np.array(spec.values), col["diverged"].astype(bool),
                      tuple(r["reason"] for r in rows), col["settling"], col["overshoot"],
                      col["tracking"], col["torque"], col["peak"], col["residual"],
                      col["point_settling"], col["growth"], col["rate_ratio"],
                      str(sw.scen.path), first["T"], first["delta"])


def _diverged(spec: GainSpec, reason: str) -> dict:
    nan = np.full(len(spec.points), math.nan)
    return {"diverged": True, "reason": reason, "settling": math.nan,
            "overshoot": math.nan, "tracking": math.nan, "torque": math.nan, "peak": nan,
            "residual": nan, "point_settling": nan, "growth": nan, "rate_ratio": math.nan,
            "T": math.nan, "delta": math.nan}


def measure_gain(r, spec: GainSpec) -> dict:
    """The measures of one run's results (:class:`maneuver.results.SlewResults`) of the
    swept joint and the points (module docstring), a dict of floats and (npts,) arrays."""
    c = r.control[spec.joint]
    ref, e = c["reference"], c["tracking_error"]
    j = r.joints.index(spec.joint)
    T = r.slew.scripts[j].end_time
    delta = float(ref[-1] - ref[0])
    after = r.t >= T - 1e-9 * max(1.0, T)
    peak, residual, point_settling, _ = measure(
        r.t, {p: r.elastic[p] for p in spec.points}, r.torque, T, spec.point_band)
    growth = [growth_rate(r.t[after], np.linalg.norm(r.elastic[p][after], axis=1))
              for p in spec.points]
    q = r.q[:, j]
    return {"diverged": False, "reason": "",
            "settling": settling_time(r.t[after], np.abs(e[after]), spec.band * abs(delta)),
            "overshoot": max(0.0, float(np.max(np.sign(delta) * (q - ref[-1]))) / abs(delta)),
            "tracking": float(np.abs(e).max()),
            "torque": float(np.abs(c["applied_torque"]).max()),
            "peak": peak, "residual": residual, "point_settling": point_settling,
            "growth": np.array(growth),
            "rate_ratio": float(np.max(r.monitor["rate_ratio"])), "T": T, "delta": delta}


def settling_time(t: np.ndarray, x: np.ndarray, band: float) -> float:
    """t_s - t[0], t_s the last instant where x (n,) >= 0 passes above ``band``, linear
    between the samples on either side (0: never above; NaN: above at the end)."""
    over = np.flatnonzero(x > band)
    if not len(over):
        return 0.0
    k = over[-1]
    if k == len(x) - 1:
        return math.nan
    s = (x[k] - band) / (x[k] - x[k + 1])
    return float(t[k] + s * (t[k + 1] - t[k]) - t[0])


def growth_rate(t: np.ndarray, x: np.ndarray) -> float:
    """The least-squares slope (1/s) of ln x at x's local maxima in the second half of the
    window t (n,); NaN with fewer than three maxima (no oscillation to fit)."""
    keep = t >= 0.5 * (t[0] + t[-1])
    t, x = t[keep], x[keep]
    if len(x) < 3:
        return math.nan
    top = (x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)
    if top.sum() < 3:
        return math.nan
    return float(np.polyfit(t[1:-1][top], np.log(x[1:-1][top]), 1)[0])
