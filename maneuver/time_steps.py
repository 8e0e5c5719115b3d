"""The time grid of a slew: the step policy of ``maneuver run`` and ``maneuver sweep``.

What it holds: the loads a slew applies (:func:`slew_loads`, their breakpoints are samples),
the step and sample count (:func:`grid_plan`, without building the grid), the modes the
forcing excites (:func:`excited_shares`, :func:`top_frequency`) and the samples themselves
(:func:`time_grid`). It opens and builds nothing: the database comes in opened
(:mod:`maneuver.database_cache`).

The rule, written down:

The time step: every slew and load breakpoint on the grid; at least 200 steps per move; the
joint angle changes by at most a tenth of the database's grid step per step (so the
switching and interpolation see every cell); 10 steps per shortest load feature; system
modes at least 2 steps per period of the highest mode the forcing excites wherever the
forcing varies (Nyquist; the step is halved until it holds, see grid_plan: the exact
update takes the forcing linear between samples, and the error of that, periodic in the
step, is resonant with a mode whose period is the step: 0.62 % of the peak on the shipped
two-link arm, whose second mode passes 1/dt = 56 Hz, 0.0003 % at 2 steps per period of
its fourth). A mode the forcing does not reach needs no step of its own: the highest
tracked modes whose quasistatic shares of the points' peak (:func:`top_frequency`)
together stay below ``UNRESOLVED`` are left out of the bound, an error at most their
response; on a free base every tracked mode counts. The modes that remain get
``EXCITED_STEPS`` = 4 steps per period, not 2: the record is read between its samples
by linear interpolation (``maneuver compare``, a plot), and at 2 the spin-up's tip
against the engine on the engine's own samples went from 0.03 % to 0.052 % of the peak
(Kane's, W = 0.4 rad/s) where the integration itself moved by 8e-5 of it. The shipped
3D arm then takes 1,701 samples instead of 3,301, the same to 3e-6 of the peak at the
common samples. The full-order references put 20 steps in the period of the highest
mode the database retains, because Newmark, unlike the exact modal update, needs them.
"""

from __future__ import annotations

import math

import numpy as np

from modal_db.errors import ScenarioError
from modal_db.fields import MAX_TIME_SAMPLES, Reader
from modal_db.scenario import Scenario

from .grid_checks import check_within_grid
from .slew import Slew


def slew_loads(scen, slew: Slew):
    """The loads named in ``[slew] loads``, with their profiles (validated when the file was
    read: :class:`maneuver.scenario.SlewScenario`)."""
    specs = {ld.name: ld for ld in scen.loads}
    out = []
    for n in slew.loads:
        if n not in specs:
            raise Reader(scen.path).fail("slew.loads", "names of [loads.<name>] tables: "
                                         + ", ".join(specs), n)
        out.append((specs[n], scen.profiles[n]))
    return out


def grid_plan(slew: Slew, load_breaks: list[float], grid_step: float | None,
              f_max: float | None, rate: float | None = None, f_top: float | None = None
              ) -> tuple[float, list[float], int, list[float]]:
    """The time grid's step dt (s), the gaps between breakpoints (s), the number of samples
    and the step of each gap (s), by the rules in the module docstring, without building
    it. ``rate``: the slew's peak joint rate (rad/s) if known; ``f_max`` (Hz): 20 steps per
    its period (the full-order references); ``f_top`` (Hz, the highest tracked mode): 2
    (system modes), in the gaps where the forcing varies."""
    moves = [seg.T for s in slew.scripts for seg in s.segments if seg.law is not None]
    dt = slew.duration / 200.0
    if moves:
        dt = min(dt, min(moves) / 200.0)
    if rate is None:
        rate = float(np.max(slew.max_rate())) if slew.scripts else 0.0
    if grid_step and rate > 0:
        dt = min(dt, grid_step / (10.0 * rate))
    bps = sorted({b for b in list(slew.breakpoints) + list(load_breaks)
                  if 0.0 < b < slew.duration})
    edges = [(a, b) for a, b in zip([0.0] + bps, bps + [slew.duration]) if b - a > 1e-12]
    gaps = [b - a for a, b in edges]
    if load_breaks:
        lb = sorted(set(load_breaks))
        lgaps = [b - a for a, b in zip(lb, lb[1:]) if b - a > 1e-12]
        if lgaps:
            dt = min(dt, min(lgaps) / 10.0)
    if f_max:
        dt = min(dt, 1.0 / (20.0 * f_max))
    dts = [dt] * len(gaps)
    if f_top and dt > 0.5 / f_top:
        # Halved until Nyquist holds, not set to it: the step stays the slew's own step over
        # a power of 2, so that the stretched copies of one path in a sweep still sample
        # common points of it (maneuver.sweep, their data interpolated once). Only where
        # the forcing varies: over a hold without loads it is constant, and the update is
        # exact at any step.
        fine = dt / 2.0 ** math.ceil(math.log2(dt * 2.0 * f_top))
        dts = [dt if not slew.loads and _still(slew, a, b) else fine for a, b in edges]
        dt = fine
    count = sum(max(1, math.ceil(g / h - 1e-9)) for g, h in zip(gaps, dts)) + 1
    return dt, gaps, count, dts


def _still(slew: Slew, a: float, b: float) -> bool:
    """No joint moves over [a, b] (s): rate and acceleration zero at its quarter points
    (a gap lies between breakpoints, so one segment or hold per joint covers it)."""
    if not slew.scripts:
        return True
    _, v, acc = slew(a + (b - a) * np.array([0.25, 0.5, 0.75]))
    return not (np.any(v) or np.any(acc))


#: The summed share of the points' peak (quasistatic, :func:`top_frequency`) that the
#: highest tracked modes may carry and still have no step of their own: a tenth of the
#: default tolerance of 1 %. Their error is at most their response (0.62 % of the peak out
#: of a 5.7 % share, the two-link arm's second mode passing 1/dt, module docstring).
UNRESOLVED = 1e-3

#: Steps per period of the highest mode the forcing excites (module docstring).
EXCITED_STEPS = 4


def top_frequency(db, shares: np.ndarray | None = None) -> float | None:
    """The system-modes time step's Nyquist bound (Hz; module docstring): the highest
    frequency anywhere on the database's grid of the modes that count, None if none does.
    ``shares`` (k,): each tracked mode's share of the slew's peak
    (:func:`maneuver.system_modes.excitation_shares`); the modes are taken from the highest
    (their largest frequency on the grid) down and left out while their shares sum to at
    most :data:`UNRESOLVED`. None: every tracked mode counts."""
    w = db.data["omega"]
    if not w.size:
        return None
    f = w.reshape(-1, w.shape[-1]).max(axis=0) / (2 * math.pi)
    if shares is None:
        return float(f.max())
    order = np.argsort(f)[::-1]
    dropped = np.cumsum(np.asarray(shares, dtype=float)[order]) <= UNRESOLVED
    kept = order[~dropped]
    return float(f[kept].max()) if len(kept) else None


def excited_shares(scen: Scenario, slew: Slew, loads, load_breaks: list[float], db,
                   grid_step: float | None) -> np.ndarray | None:
    """Each tracked mode's share of the slew's peak (:func:`top_frequency`), from the slew
    sampled on its time grid without the Nyquist bound; None on a free base, whose motion
    (and so its forcing) is known only on the final grid."""
    from .system_modes import excitation_shares

    if scen.base == "free":
        return None
    t = time_grid(slew, load_breaks, grid_step, None)
    q, v, a = slew(t)
    check_within_grid(scen, db, t, q)  # before interpolating there: the slew's own message
    values = np.zeros((len(t), len(db.load_names)))
    for spec, prof in loads:
        values[:, db.load_names.index(spec.name)] = prof.value(t)
    return excitation_shares(db, q, v, a, values)


def time_grid(slew: Slew, load_breaks: list[float], grid_step: float | None,
              f_max: float | None, source=None, count_only: bool = False,
              rate: float | None = None, f_top: float | None = None) -> np.ndarray:
    """Time samples (s) of :func:`grid_plan`; more than ``MAX_TIME_SAMPLES`` is a
    ScenarioError naming ``source`` (checked before allocating; ``count_only``: only that
    check, returning an empty array)."""
    dt, gaps, count, dts = grid_plan(slew, load_breaks, grid_step, f_max, rate, f_top)
    if count > MAX_TIME_SAMPLES:
        moves = [seg.T for s in slew.scripts for seg in s.segments if seg.law is not None]
        shortest = min(moves) if moves else slew.duration
        raise ScenarioError(source, "slew", f"a slew of at most {MAX_TIME_SAMPLES:,} time "
                            f"samples (the step is {dt:.3g} s, from the shortest move "
                            f"{shortest:.3g} s, the grid and the modes; the duration "
                            f"{slew.duration:.3g} s)", f"{count:.3g} samples")
    if count_only:
        return np.zeros(0)
    # Piecewise uniform between breakpoints, so every breakpoint is a sample.
    t = [0.0]
    start = 0.0
    for g, h in zip(gaps, dts):
        n = max(1, math.ceil(g / h - 1e-9))
        t.extend(start + g * np.arange(1, n + 1) / n)
        start += g
    return np.array(t)
