"""Trade studies: a family of slews from one modal database, integrated as a batch.

A sweep takes the scenario's ``[slew]`` as the shape of the motion and varies its duration
and its motion law. For each duration T and profile, every segment of every joint's script
is stretched in time by T / T0 (T0 the end of the scripted motion; angles unchanged), each
``move`` and ``waypoints`` piece takes the profile's law (``"scripted"`` keeps its own; a
``path`` keeps its spline, stretched), and ``settle`` seconds of free vibration follow. The
loads of ``[slew] loads`` act as scripted (not stretched), times ``load_scale``. Each slew
has the time grid ``maneuver run`` would give it (:func:`maneuver.time_steps.time_grid`); the family
is integrated together by :func:`maneuver.system_modes.integrate_batch`.

What is measured, per slew (``docs/slews-and-sweeps.md``), at each named point P with
u_P(t) its elastic displacement (base frame, m) and T the end of the motion:

* ``peak``: max |u_P(t)| over the whole run;
* ``residual``: max |u_P(t)| over [T, T + settle], the residual vibration amplitude;
* ``settling``: the time after T at which |u_P| last exceeds ``band`` (0 if it never does
  after T; NaN if it still does at the end of the window: not settled);
* ``torque``: max |tau_j(t)| of each joint's total torque (rigid and elastic);
* ``rate_ratio``: the largest rate ratio of the validity monitor, max_j |q'_j| / omega_1;
* ``peak_stress``: with ``[stresses]`` and a database with section forces, the largest von
  Mises stress of each body of ``[stresses]`` over the run (:mod:`maneuver.section_loads`,
  :mod:`maneuver.stresses`; Pa).

The shortest slew that meets limits (:func:`find_shortest`): the durations of the sweep are
scanned from the shortest; the first that meets every limit, and the one before it, bracket
the answer, which rounds of ``ROUND`` durations in the bracket (each round one batch) narrow
to ``rel_tol`` of the duration. Between the scanned durations a narrow window that meets
the limits can be missed (the residual of a rest-to-rest move oscillates with T): the answer
is the shortest on the scan, refined.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from modal_db.database import interpolate_many
from modal_db.errors import ScenarioError
from modal_db.fields import MAX_TIME_SAMPLES, Reader
from modal_db.kinematics import frame_placements
from modal_db.scenario import Scenario

from .rigid import rigid_torques_many
from .section_loads import check_sections, section_histories
from .shaping import SHAPERS, PendingShaper, ShapedLaw, tune
from .slew import LAWS, MAX_DURATION, Segment, Slew, motion_law, slew_for, slew_section
from .stresses import stresses as stress_of
from .system_modes import advance_batch

PROFILES = ("scripted",) + LAWS + tuple(f"{law}+{s}" for law in LAWS for s in SHAPERS)
MAX_SLEWS = 10_000
#: Samples integrated in one batch (slews x padded time samples): the modal data of each
#: sample, ~100 floats for the shipped scenarios, stay under ~200 MB.
BATCH_SAMPLES = 250_000
ROUND = 8


@dataclass(frozen=True)
class SweepSpec:
    """``[sweep]``: durations (s) of the motion, profiles, settle time (s), settling band
    (m, or None: no settling time), the points measured and a scale on the loads."""

    durations: tuple[float, ...]
    profiles: tuple[str, ...]
    settle: float | None  # None until resolved: the [slew]'s own free vibration
    band: float | None
    points: tuple[str, ...]
    load_scale: float = 1.0
    #: The [slew] model the family runs with: the file's, or "quasistatic" where the file
    #: names none (the batch integrator carries the quasistatic model only).
    model: str = "quasistatic"


@dataclass(frozen=True)
class SweepResult:
    """One row per slew (m rows): ``profile`` (m,) and ``duration`` (m,) s; ``peak``,
    ``residual``, ``settling`` (m, npts) m, m, s; ``torque`` (m, nq) N m; ``rate_ratio``
    (m,); the names of ``points`` and ``joints``; the scenario's file; ``peak_stress``:
    body -> (m,) Pa, the bodies of ``[stresses]`` (empty without)."""

    profile: tuple[str, ...]
    duration: np.ndarray
    peak: np.ndarray
    residual: np.ndarray
    settling: np.ndarray
    torque: np.ndarray
    rate_ratio: np.ndarray
    points: tuple[str, ...]
    joints: tuple[str, ...]
    source: str
    peak_stress: Mapping[str, np.ndarray] = field(default_factory=dict)


def motion_end(slew: Slew) -> float:
    """End of the last scripted segment (s)."""
    return max((s.end_time for s in slew.scripts), default=0.0)


def parse_sweep(rd: Reader, t, scen: Scenario, slew: Slew, model_given: bool) -> SweepSpec:
    """Validate ``[sweep]`` (``docs/slews-and-sweeps.md``).

    Parameters
    ----------
    rd
        The scenario file's reader.
    t
        The ``[sweep]`` table as read.
    scen
        The scenario's structure, validated (its points).
    slew
        Its ``[slew]`` (:func:`maneuver.slew.parse_slew`), the motion the family stretches.
    model_given
        Whether ``[slew]`` names its model (else the family's is "quasistatic").
    """
    if not isinstance(t, Mapping):
        raise rd.fail("sweep", "a [sweep] table with durations (and profiles, settle, band)",
                      t)
    rd.known(t, "sweep", ("durations", "profiles", "settle", "band", "points", "load_scale"))
    if motion_end(slew) <= 0:
        raise rd.fail("slew.joints", "a scripted motion to stretch", "none")
    d = t.get("durations")
    if isinstance(d, Mapping):
        rd.known(d, "sweep.durations", ("from", "to", "count", "spacing"))
        lo = rd.number(d, "from", "sweep.durations", positive=True, unit="s")
        hi = rd.number(d, "to", "sweep.durations", positive=True, unit="s")
        n = rd.integer(d, "count", "sweep.durations", minimum=1, maximum=MAX_SLEWS)
        spacing = rd.string(d, "spacing", "sweep.durations", default="linear",
                            choices=("linear", "log"))
        if hi < lo:
            raise rd.fail("sweep.durations.to", f"a duration >= from ({lo:g} s)", hi)
        durations = np.geomspace(lo, hi, n) if spacing == "log" else np.linspace(lo, hi, n)
    else:
        durations = np.array(rd.number_list(t, "durations", "sweep", positive=True))
        if not 1 <= len(durations) <= MAX_SLEWS:
            raise rd.fail("sweep.durations", f"1 to {MAX_SLEWS:,} durations (s)",
                          len(durations))
    if durations.max() > MAX_DURATION:
        raise rd.fail("sweep.durations", f"durations <= {MAX_DURATION:g} s",
                      float(durations.max()))
    profiles = t.get("profiles", ["scripted"])
    if (not isinstance(profiles, list) or not profiles
            or any(p not in PROFILES for p in profiles) or len(set(profiles)) < len(profiles)):
        raise rd.fail("sweep.profiles", "a list of distinct profiles among "
                      + ", ".join(PROFILES), profiles)
    if len(durations) * len(profiles) > MAX_SLEWS:
        raise rd.fail("sweep.durations", f"at most {MAX_SLEWS:,} slews (durations x "
                      "profiles)", len(durations) * len(profiles))
    # Absent: the [slew]'s free vibration after its motion, once its moves are tuned
    # (:func:`prepare`: a shaped move's length depends on the structure's modes).
    settle = rd.number(t, "settle", "sweep", default=None, positive=True, unit="s")
    band = rd.number(t, "band", "sweep", positive=True, unit="m") if "band" in t else None
    names = [p.name for p in scen.points]
    points = t.get("points", names)
    if (not isinstance(points, list) or not points
            or any(p not in names for p in points)):
        raise rd.fail("sweep.points", "names of [points.<name>] tables: " + ", ".join(names),
                      points)
    scale = rd.number(t, "load_scale", "sweep", default=1.0)
    if not math.isfinite(scale):
        raise rd.fail("sweep.load_scale", "a finite number", scale)
    return SweepSpec(tuple(float(x) for x in durations), tuple(profiles), settle,
                     band, tuple(points), float(scale),
                     slew.model if model_given else "quasistatic")


def _with_settle(scen: Scenario, spec: SweepSpec, slew: Slew) -> SweepSpec:
    """``spec`` with its default settle time: the tuned ``slew``'s free vibration after the
    motion."""
    if spec.settle is not None:
        return spec
    tail = slew.duration - motion_end(slew)
    if tail <= 0:
        raise Reader(scen.path).fail("sweep.settle", "a settle time after the motion (s): "
                                     "the [slew] has no free vibration after it", None)
    return replace(spec, settle=float(tail))


def profile_law(profile: str):
    """The law of a sweep profile: a motion law, or ``"<law>+<shaper>"``, a shaper still to
    be tuned (:class:`maneuver.shaping.PendingShaper`, first mode); None for "scripted"."""
    if profile == "scripted":
        return None
    name, _, shaper = profile.partition("+")
    law = motion_law(name)
    return PendingShaper(law, shaper, 1) if shaper else law


def stretched(slew: Slew, duration: float, profile: str, settle: float,
              source=None) -> Slew:
    """The scripted motion stretched to end at ``duration`` (s) with ``profile`` (module
    docstring), then ``settle`` s of free vibration. A tuned shaper keeps its impulses (s);
    a move shorter than its shaper is refused, naming ``sweep.durations``."""
    f = duration / motion_end(slew)
    law = profile_law(profile)
    scripts = []
    for script in slew.scripts:
        segs = []
        for seg in script.segments:
            if hasattr(seg, "stretched"):  # a path or a rate change: its own time scaled
                segs.append(seg.stretched(f))
                continue
            new = seg.law if seg.law is None or law is None else law
            if isinstance(new, ShapedLaw):
                if new.t[-1] >= seg.T * f:
                    raise ScenarioError(source, "sweep.durations", f"durations whose moves "
                                        f"outlast their {new.kind.upper()} shaper "
                                        f"({new.t[-1]:.4g} s)", duration)
                new = new.retimed(seg.T * f)
            segs.append(Segment(seg.t0 * f, seg.T * f, seg.q0, seg.q1, new))
        scripts.append(replace(script, segments=tuple(segs)))
    return replace(slew, duration=duration + settle, scripts=tuple(scripts))


@dataclass(frozen=True)
class Sweep:
    """What a sweep works on: the scenario, its structure, the database, the scripted slew,
    its loads and ``[sweep]``."""

    scen: Scenario
    st: object
    db: object
    slew: Slew
    loads: list
    spec: SweepSpec
    tuned: dict = field(default_factory=dict)  # shaped profile -> its tuned slew
    stresses: object = None  # maneuver.stresses.StressSpec, with bodies, or None
    recovery: str | None = None  # of the section forces, when stresses are measured

    def family(self, durations=None, profile=None) -> list[tuple[str, float, Slew]]:
        """(profile, duration, slew) of the sweep, or of given durations of one profile."""
        profiles = self.spec.profiles if profile is None else (profile,)
        durations = self.spec.durations if durations is None else durations
        for p in profiles:
            if "+" in p and p not in self.tuned:  # a shaped profile asked for afresh
                self.tuned[p] = tune(stretched(self.slew, motion_end(self.slew), p,
                                               self.spec.settle), self.st, self.scen.path)
        return [(p, float(T), stretched(self.tuned.get(p, self.slew), float(T),
                                        "scripted" if p in self.tuned else p,
                                        self.spec.settle, self.scen.path))
                for p in profiles for T in durations]

    def run(self, family: list[tuple[str, float, Slew]] | None = None) -> SweepResult:
        """The sweep's own family (default) or another one, integrated."""
        fam = self.family() if family is None else family
        return run_family(self.scen, self.st, self.db, self.slew, self.loads, self.spec, fam,
                          None if self.recovery is None else (self.stresses, self.recovery))


def prepare(scen, db_path: str | None = None, log=None) -> Sweep:
    """Check the family's slews and time samples before opening, completing or building the
    database, as ``maneuver run`` does; build the structure once.

    Parameters
    ----------
    scen
        The scenario with its ``[slew]`` and ``[sweep]`` (durations), read by
        :func:`maneuver.scenario.load_scenario`.
    db_path
        The database; None: the cache beside the scenario (:func:`maneuver.run.run_slew`).
    log
        Called with each progress line, or None.
    """
    from .database_cache import resolve_database
    from .grid_checks import check_turned_loads
    from .time_steps import grid_plan, slew_loads

    stress_spec = scen.stresses
    slew = slew_section(scen)
    if scen.sweep is None:
        raise Reader(scen.path).fail("sweep", "a [sweep] table with durations (and "
                                     "profiles, settle, band)", None)
    spec = scen.sweep
    st = scen.structure
    slew = replace(slew_for(scen, st), model=spec.model)
    if slew.model != "quasistatic":
        raise ScenarioError(scen.path, "slew.model", "'quasistatic' for a sweep (the complete "
                            "model is not built for batches)", slew.model)
    if slew.transfer != "interpolate":
        raise ScenarioError(scen.path, "slew.transfer", "'interpolate' for a sweep",
                            slew.transfer)
    spec = _with_settle(scen, spec, slew)
    loads = slew_loads(scen, slew)
    if loads and scen.base == "free":
        # A free base's motion is stretched with the joints' (zero momentum scales as
        # 1 / f); a load changes the momentum by its own, unstretched impulse.
        raise ScenarioError(scen.path, "slew.loads", "no loads on a free base in a sweep "
                            "(they drive the base, whose stretched motion does not hold "
                            "them; `maneuver run` applies them)", list(slew.loads))
    # Each shaped profile tuned once: stretching keeps the path and the base law, so the
    # tuned frequency is the same at every duration.
    tuned = {p: tune(stretched(slew, motion_end(slew), p, spec.settle), st, scen.path)
             for p in spec.profiles if "+" in p}
    sw = Sweep(scen, st, None, slew, loads, spec, tuned)
    # Every slew of the family valid, and their time samples counted, on the scenario's own
    # grid, before a database is opened or built.
    family = sw.family()
    dspec = scen.database
    steps = [] if dspec is None else [float(np.min(np.abs(np.diff(a))))
                                      for a in dspec.axes if len(a) > 1]
    if dspec is not None:
        check_turned_loads(scen, dspec.turns, slew, loads)
    breaks = [b for _, prof in loads for b in prof.breakpoints]
    total = sum(grid_plan(s, breaks, min(steps) if steps else None, None)[2]
                for _, _, s in family)
    if total > MAX_TIME_SAMPLES:
        raise ScenarioError(scen.path, "sweep.durations", f"a family of at most "
                            f"{MAX_TIME_SAMPLES:,} time samples in all", f"{total:,}")
    db, how = resolve_database(scen, db_path, log or (lambda m: None), structure=st)
    if log:
        log(how)
    recovery = check_sections(db, stress_spec)
    return replace(sw, db=db, stresses=stress_spec,
                   recovery=recovery if stress_spec.bodies else None)


def run_family(scen: Scenario, st, db, slew: Slew, loads: list, spec: SweepSpec,
               family: list[tuple[str, float, Slew]], stresses=None) -> SweepResult:
    """Integrate a family of slews (:meth:`Sweep.family`) on database ``db`` in batches and
    measure each (module docstring); ``stresses``: (StressSpec, recovery) to measure the
    peak stresses too, or None."""
    from .grid_checks import check_within_grid
    from .time_steps import time_grid, top_frequency

    load_breaks = [b for _, prof in loads for b in prof.breakpoints]
    steps = [float(np.min(np.abs(np.diff(ax)))) for ax in db.axes if len(ax) > 1]
    groups, f = _groups(family)
    # A stretched copy's peak rate is its base's over f: sampled once per group.
    rates = {g: float(np.max(base.max_rate())) if base.scripts else 0.0
             for g, (base, _, _) in enumerate(groups)}
    member_group = {i: g for g, (_, _, members) in enumerate(groups) for i in members}
    f_top = top_frequency(db)
    grids = [time_grid(s, load_breaks, min(steps) if steps else None, None, scen.path,
                       rate=rates[member_group[i]] / f[i], f_top=f_top)
             for i, (_, _, s) in enumerate(family)]
    grouping = (groups, f, member_group, stresses)
    rows = []
    order = np.argsort([len(g) for g in grids])  # batches of similar lengths pad little
    batch: list[int] = []
    for idx in order:
        n_max = max([len(grids[i]) for i in batch] + [len(grids[idx])])
        if batch and n_max * (len(batch) + 1) > BATCH_SAMPLES:
            rows += _batch(scen, st, db, loads, spec, family, grids, batch, check_within_grid,
                           grouping)
            batch = []
        batch.append(int(idx))
    if batch:
        rows += _batch(scen, st, db, loads, spec, family, grids, batch, check_within_grid,
                       grouping)
    rows.sort(key=lambda r: r[0])
    peak, residual, settling, torque, ratio = (np.array([r[k] for r in rows])
                                               for k in range(1, 6))
    stress = {b: np.array([r[6][b] for r in rows]) for b in (rows[0][6] if rows else {})}
    return SweepResult(tuple(p for p, _, _ in family), np.array([T for _, T, _ in family]),
                       peak, residual, settling, torque, ratio, spec.points,
                       tuple(j.name for j in scen.movable), str(scen.path), stress)


def _groups(family) -> tuple[list[tuple[Slew, float, list[int]]], np.ndarray]:
    """The family's members grouped by the path they stretch: (base slew, its motion's
    end T0, member indices) per group, and each member's stretch f = T / T0."""
    groups: list[tuple[Slew, float, list[int]]] = []
    f = np.ones(len(family))
    for i, (_, _, slew) in enumerate(family):
        T = motion_end(slew)
        for base, T0, members in groups:
            if _same_path(slew, base, T / T0, np.linspace(0.0, T, SAME_PATH_SAMPLES)):
                f[i] = T / T0
                members.append(i)
                break
        else:
            groups.append((slew, T, [i]))
    return groups, f


def _batch(scen, st, db, loads, spec, family, grids, members, check_within_grid,
           grouping) -> list:
    """Integrate the slews ``members`` of ``family`` together; one row of measures each.

    A family of stretched slews passes through the same configurations: a slew stretched by
    f = T / T0 is at time t where its unstretched base is at u = t / f,

        q(t) = Q(u),  q'(t) = Q_u(u) / f,  q''(t) = Q_uu(u) / f^2,

    so its rigid torque, gravity-free, is tau(t) = rnea(Q, Q_u, Q_uu)(u) / f^2, its points'
    body rotations are those of Q(u), and its rigid-motion forcing is
    -(L(Q) Q_uu + Q_u^T H(Q) Q_u) / f^2. The kinematics (Pinocchio) and the interpolation
    of the database are done once per distinct u (to 2^-46 of T0), not once per sample of
    every slew (:func:`_path_points`); the members whose base this does not reproduce
    (checked on samples, :func:`_groups`) are their own group."""
    t, values, left, count = _padded(db, loads, spec, grids, members)
    S, n = t.shape
    nq = len(scen.movable)
    all_groups, f_all, member_group, stresses = grouping
    f = f_all[members]
    local: dict[int, list[int]] = {}
    for r, i in enumerate(members):
        local.setdefault(member_group[i], []).append(r)
    groups = [(all_groups[g][0], all_groups[g][1], rows) for g, rows in local.items()]
    Q, Qu, Quu, Quu_left, index = _path_points(groups, t, f)
    for r in range(S):
        check_within_grid(scen, db, t[r, :count[r]], Q[index[r, :count[r]]])
    fids = [st.tree.point_frames[name] for name in db.point_names]
    frames = (frame_placements(st.tree, db.q, fids)[1], frame_placements(st.tree, Q, fids)[1])
    table = interpolate_many(db, Q, frames, family[0][2].basis == "orthonormal",
                             family[0][2].interpolation == "cubic")
    quad, tau0 = _rigid_terms(scen, st, table, Q, Qu, Quu)
    f2 = (f * f)[:, None, None]
    p, p_left = (-(np.einsum("ukj,uj->uk", table["rigid_influence"], acc) + quad)[index] / f2
                 for acc in (Quu, Quu_left))
    if loads:
        maps = table["load_maps"][index]
        p = p + np.einsum("snl,snlk->snk", values, maps)
        p_left = p_left + np.einsum("snl,snlk->snk", left, maps)
    rate = np.abs(Qu[index]).max(axis=2) / f[:, None] if nq else np.zeros((S, n))
    run = advance_batch(db, t, table, index, p, count,
                        family[members[0]][2].damping_ratio, spec.points, rate, p_left,
                        family[members[0]][2].kinematics == "second-order")
    out = []
    for r, i in enumerate(members):
        m = count[r]
        tau = tau0[index[r, :m]] / f[r] ** 2 + run.elastic_torque[r, :m]
        idx = index[r, :m]
        peaks = {} if stresses is None else _peak_stresses(
            db, st, stresses, family[i][2], Q[idx], Qu[idx] / f[r], Quu[idx] / f[r] ** 2,
            values[r, :m], run.eta[r, :m])
        out.append((i, *measure(t[r, :m], {p: run.elastic[p][r, :m] for p in spec.points},
                                tau, family[i][1], spec.band),
                    float(run.rate_ratio[r, :m].max()), peaks))
    return out


def _peak_stresses(db, st, stresses, slew: Slew, q, v, a, values, eta) -> dict[str, float]:
    """The largest von Mises stress (Pa) of each body of ``stresses`` (StressSpec,
    recovery) over one slew of a batch, from its samples' q, q', q'' (n, nq), load values
    (n, L) and modal coordinates (n, k)."""
    spec, recovery = stresses
    forces = section_histories(db, st, q, v, a, values, eta, recovery,
                               slew.basis == "orthonormal", slew.interpolation == "cubic")
    return {b: float(stress_of(sec, forces[b])[..., 2].max()) for b, sec in spec.bodies.items()}


def _padded(db, loads, spec, grids, members):
    """The members' time grids padded to one length, (S, n), with their load values (S, n,
    L) and the values' left limits, and the valid samples per member. The padding: steps
    of the last length, at rest, unloaded (never read: the update is causal)."""
    n = max(len(grids[i]) for i in members)
    S = len(members)
    t = np.zeros((S, n))
    values = np.zeros((S, n, len(db.load_names)))
    left = np.zeros_like(values)
    count = np.array([len(grids[i]) for i in members])
    for r, i in enumerate(members):
        g = grids[i]
        m = len(g)
        t[r, :m] = g
        t[r, m:] = g[-1] + (g[-1] - g[-2]) * np.arange(1, n - m + 1)
        for load, prof in loads:
            c = db.load_names.index(load.name)
            values[r, :m, c] = spec.load_scale * prof.value(g)
            left[r, :m, c] = spec.load_scale * prof.value(g, left=True)
    return t, values, left, count


def _path_points(groups, t: np.ndarray, f: np.ndarray):
    """The distinct points of the groups' paths their members' samples t (S, n) pass
    through: Q, Q_u, Q_uu and Q_uu's left limits (U, nq) of the bases, and the row of each
    sample (S, n). A sample on a breakpoint, where q'' may jump, takes the base evaluated
    exactly there with both limits (a shift of 1e-13 s across the jump would take the
    other side): the values its single run takes."""
    S, n = t.shape
    index = np.zeros((S, n), dtype=np.int64)
    Q, Qu, Quu, Quu_left, offset = [], [], [], [], 0
    for base, T0, rows in groups:
        u_raw = t[rows] / f[rows, None]
        u = np.minimum(u_raw, T0)  # at rest after the motion
        key = np.rint(u / T0 * 2.0**46).astype(np.int64)
        uniq, inverse = np.unique(key, return_inverse=True)
        index[rows] = offset + inverse.reshape(len(rows), n)
        qu, vu, au = base(uniq * (T0 / 2.0**46))
        Q.append(qu)
        Qu.append(vu)
        Quu.append(au)
        Quu_left.append(au)
        offset += len(uniq)
        bps = np.array(base.breakpoints)
        if not len(bps):
            continue
        k = np.clip(np.searchsorted(bps, u_raw), 1, max(len(bps) - 1, 1))
        near = np.where(np.abs(u_raw - bps[k - 1]) < np.abs(u_raw - bps[np.minimum(
            k, len(bps) - 1)]), k - 1, np.minimum(k, len(bps) - 1))
        on = np.abs(u_raw - bps[near]) <= 1e-12 * max(T0, 1.0)
        qb, vb, ab = base(bps)
        Q.append(qb)
        Qu.append(vb)
        Quu.append(ab)
        Quu_left.append(base.left_accelerations(bps, ab))
        sub = index[rows]
        sub[on] = offset + near[on]
        index[rows] = sub
        offset += len(bps)
    Q, Qu, Quu, Quu_left = (np.concatenate(x) for x in (Q, Qu, Quu, Quu_left))
    return Q, Qu, Quu, Quu_left, index


def _rigid_terms(scen, st, table, Q, Qu, Quu):
    """At the path's points: the forcing's quadratic-velocity (and, for a free base, base
    acceleration) part (U, k), at unit stretch, and the rigid joint torques (U, nq). The
    free base's motion conserves zero momentum: its twist and acceleration, and so the
    classical acceleration the database's base_influence multiplies, scale as the joints'
    (:mod:`maneuver.base`); the torques need no base pose (gravity-free)."""
    nq = Q.shape[1]
    quad = np.einsum("ukij,ui,uj->uk", table["velocity_influence"], Qu, Qu) if nq else 0.0
    if scen.base != "free":
        return quad, rigid_torques_many(st, Q, Qu, Quu)
    from .base import base_rates
    from .rigid import base_frame_motion
    vb, ab = base_rates(st, Q, Qu, Quu)
    pose = np.tile(pin_neutral_base(st), (len(Q), 1))
    terms = [base_frame_motion(st, Q[i], (pose[i], vb[i], ab[i])) for i in range(len(Q))]
    acc_b = np.array([x[0] for x in terms])
    # The base's angular velocity scales as the joint rates: its products with itself and
    # with them as the rates' products, 1 / f^2.
    nu = np.concatenate([np.array([x[1] for x in terms]), Qu], axis=1)
    quad = quad + np.einsum("ukj,uj->uk", table["base_influence"], acc_b)
    quad = quad + np.einsum("ukij,ui,uj->uk", table["base_rate_influence"], nu, nu)
    return quad, rigid_torques_many(st, Q, Qu, Quu, (pose, vb, ab))


def pin_neutral_base(st) -> np.ndarray:
    """The free flyer's neutral configuration (7,): a pose for quantities that need one but
    do not depend on it."""
    import pinocchio as pin
    return pin.neutral(st.tree.model)[:7]


#: Samples on which a member is checked to be a stretched copy of its group's base.
SAME_PATH_SAMPLES = 16


def _same_path(slew: Slew, base: Slew, f: float, t: np.ndarray) -> bool:
    """Whether ``slew`` is ``base`` stretched by f in time (q(t) = Q(t / f), rates scaled),
    on SAME_PATH_SAMPLES of its samples t, to 1e-12 of the motion's angles and rates."""
    pick = t[np.linspace(0, len(t) - 1, SAME_PATH_SAMPLES).astype(int)]
    q, v, a = slew(pick)
    Q, V, A = base(np.minimum(pick / f, motion_end(base)))
    scale = max(np.abs(Q).max(), 1.0)
    return bool(np.abs(q - Q).max() <= 1e-12 * scale
                and np.abs(v * f - V).max() <= 1e-12 * max(np.abs(V).max(), 1e-300)
                and np.abs(a * f * f - A).max() <= 1e-12 * max(np.abs(A).max(), 1e-300))


def measure(t: np.ndarray, elastic: dict, torque: np.ndarray, motion_end_s: float,
            band: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """peak, residual, settling per point (npts,) and peak torque per joint (nq,) of one run
    (module docstring). The same function measures a sweep's slews and a single run's
    results (``maneuver run``), so the two can be compared."""
    after = t >= motion_end_s - 1e-9 * max(1.0, motion_end_s)
    peak, residual, settling = [], [], []
    for u in elastic.values():
        mag = np.linalg.norm(u, axis=1)
        peak.append(mag.max())
        residual.append(mag[after].max())
        if band is None:
            settling.append(math.nan)
            continue
        tw, mw = t[after], mag[after]
        over = np.flatnonzero(mw > band)
        if not len(over):
            settling.append(0.0)
        elif over[-1] == len(mw) - 1:
            settling.append(math.nan)  # still outside the band at the end of the window
        else:
            settling.append(float(tw[over[-1]] - motion_end_s))
    tau = np.abs(torque).max(axis=0) if torque.size else np.zeros(torque.shape[1])
    return np.array(peak), np.array(residual), np.array(settling), tau


@dataclass(frozen=True)
class Limits:
    """Limits a slew must meet (None: not limited): residual and peak elastic displacement
    (m) at ``point``, peak torque of any joint (N m), peak von Mises stress of any body of
    ``[stresses]`` (Pa)."""

    point: str
    residual: float | None = None
    peak: float | None = None
    torque: float | None = None
    stress: float | None = None

    def met(self, res: SweepResult, row: int) -> bool:
        j = res.points.index(self.point)
        stress = max((float(x[row]) for x in res.peak_stress.values()), default=0.0)
        return all(lim is None or float(x) <= lim for lim, x in (
            (self.residual, res.residual[row, j]), (self.peak, res.peak[row, j]),
            (self.torque, res.torque[row].max() if res.torque.size else 0.0),
            (self.stress, stress)))


@dataclass(frozen=True)
class Shortest:
    """The shortest duration (s) of one profile that meets the limits, or None; the bracket
    it was found in (the longest scanned duration that fails, s, or None when the shortest
    scanned one meets them already), the number of slews integrated to find it, and
    ``check``: (method, residual m, peak m, torque N m) of one full-order run of the answer
    at the limits' point (:func:`check_shortest`), or None."""

    profile: str
    duration: float | None
    failing: float | None
    slews: int
    check: tuple | None = None


def check_shortest(sw: Sweep, found: Shortest, limits: Limits, method: str) -> Shortest:
    """The answer run once more by a full-order method (``"exudyn"``, the independent
    engine, or our ``"floating-frame"`` / ``"direct"``), measured the same way."""
    from .run import run_slew

    if found.duration is None:
        return found
    _, T, slew = sw.family([found.duration], found.profile)[0]
    r = run_slew(sw.scen, method, fps=None, slew=slew)
    peak, residual, _, torque = measure(r.t, {limits.point: r.elastic[limits.point]},
                                        r.torque, T, None)
    return replace(found, check=(method, float(residual[0]), float(peak[0]),
                                 float(torque.max()) if torque.size else 0.0))


def find_shortest(sw: Sweep, res: SweepResult, limits: Limits,
                  rel_tol: float = 1e-3) -> list[Shortest]:
    """Per profile, the shortest duration meeting ``limits`` (module docstring), from the
    sweep ``res`` and rounds of ``ROUND`` slews in the bracket, each round one batch."""
    spec = sw.spec
    out = []
    for prof in spec.profiles:
        rows = [r for r in range(len(res.profile)) if res.profile[r] == prof]
        rows.sort(key=lambda r: res.duration[r])
        ok = [limits.met(res, r) for r in rows]
        if not any(ok):
            out.append(Shortest(prof, None, float(res.duration[rows[-1]]), 0))
            continue
        first = ok.index(True)
        if first == 0:
            out.append(Shortest(prof, float(res.duration[rows[0]]), None, 0))
            continue
        lo, hi = float(res.duration[rows[first - 1]]), float(res.duration[rows[first]])
        slews = 0
        while hi - lo > rel_tol * hi:
            Ts = list(np.linspace(lo, hi, ROUND + 2)[1:-1])
            r2 = sw.run(sw.family(Ts, prof))
            slews += len(Ts)
            met = [limits.met(r2, r) for r in range(len(Ts))]
            if any(met):
                k = met.index(True)
                hi = Ts[k]
                lo = Ts[k - 1] if k else lo
            else:
                lo = Ts[-1]
        out.append(Shortest(prof, hi, lo, slews))
    return out
