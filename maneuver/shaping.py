"""Input shapers for slews: ZV, ZVD and EI, tuned to the structure's modes along the slew.

A shaper is a sequence of impulses (A_i, t_i) with sum A_i = 1 (Singer & Seering, J. Dyn.
Syst. Meas. Control 112, 1990; Singhose, Seering & Singer, ibid. 116, 1994). A shaped move is
the base move convolved with it: rest-to-rest copies of the base law, each of duration
T_b = T - t_n, started at t_i and weighted A_i,

    q(t) = q0 + (q1 - q0) sum_i A_i s((t - t_i) / T_b),

so the move still lasts T. For a mode of frequency omega and damping ratio zeta, with
K = exp(-zeta pi / sqrt(1 - zeta^2)) and T_d = 2 pi / (omega sqrt(1 - zeta^2)):

* ZV:  A = (1, K) / (1 + K),                 t = (0, T_d / 2);
* ZVD: A = (1, 2K, K^2) / (1 + K)^2,          t = (0, T_d / 2, T_d);
* EI:  A = ((1 + V) / 4, (1 - V) / 2, (1 + V) / 4), t = (0, T_d / 2, T_d), V = 0.05: the
  residual is V of the unshaped one at omega and stays below V over a band of about
  +-20 % (Singhose et al. 1994, undamped form; with damping it is used as is, with the
  damped period, an approximation).

ZV and ZVD leave no residual vibration of a linear time-invariant mode at omega: the copies'
free vibrations cancel, sum_i A_i exp((zeta omega + i omega_d) t_i) = 0.

Configuration-aware: a slew changes the structure, so omega is the chosen mode's frequency
along the base move, omega(q(t)) from the system modes at ``TUNE_POINTS`` configurations
of the unshaped slew over the segment, averaged with the weight |q''(t)| of the base move
(the excitation is the rigid-motion load -L q''; where the joint does not accelerate, no
vibration is put in). For a structure whose frequency does not change, this is that
frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SHAPERS = ("zv", "zvd", "ei")
EI_TOLERANCE = 0.05
TUNE_POINTS = 17


def impulses(kind: str, omega: float, zeta: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Amplitudes (n,) and times (n,) s of a shaper for a mode of omega (rad/s) and zeta."""
    if kind not in SHAPERS:
        raise ValueError(f"unknown shaper {kind!r}")
    s = math.sqrt(1.0 - zeta * zeta)
    K = math.exp(-zeta * math.pi / s)
    Td = 2.0 * math.pi / (omega * s)
    if kind == "zv":
        return np.array([1.0, K]) / (1.0 + K), np.array([0.0, Td / 2])
    if kind == "zvd":
        return np.array([1.0, 2 * K, K * K]) / (1.0 + K) ** 2, np.array([0.0, Td / 2, Td])
    V = EI_TOLERANCE
    return np.array([(1 + V) / 4, (1 - V) / 2, (1 + V) / 4]), np.array([0.0, Td / 2, Td])


@dataclass(frozen=True)
class ShapedLaw:
    """A normalised motion law (s, s', s'' of tau in [0, 1]) shaped by impulses (module
    docstring) for a move of duration ``T`` s. ``base``: the unshaped law; ``kind``,
    ``mode`` (1-based), ``omega`` (rad/s), ``zeta``: the tuning; ``A``, ``t``: the impulses."""

    base: object
    kind: str
    mode: int
    omega: float
    zeta: float
    T: float
    A: tuple[float, ...]
    t: tuple[float, ...]

    @property
    def base_fraction(self) -> float:
        """T_b / T, the base copies' share of the move."""
        return 1.0 - self.t[-1] / self.T

    @property
    def breaks(self) -> tuple[float, ...]:
        """tau of every start and end (and inner break) of a copy: where q'' may kink."""
        fb = self.base_fraction
        inner = (0.0,) + tuple(getattr(self.base, "breaks", ())) + (1.0,)
        return tuple(sorted({ti / self.T + fb * b for ti in self.t for b in inner}))

    def retimed(self, T: float) -> ShapedLaw:
        """The same shaper on a move of another duration (the impulses stay in seconds)."""
        return ShapedLaw(self.base, self.kind, self.mode, self.omega, self.zeta, T, self.A,
                         self.t)

    def __call__(self, tau):
        tau = np.asarray(tau, float)
        fb = self.base_fraction
        s = np.zeros_like(tau)
        ds = np.zeros_like(tau)
        dds = np.zeros_like(tau)
        for a, ti in zip(self.A, self.t):
            x = (tau - ti / self.T) / fb
            b, db, ddb = self.base(np.clip(x, 0.0, 1.0))
            # Right limits, as everywhere in a slew: a copy's end belongs to what follows.
            inside = (x >= 0.0) & (x < 1.0)
            s += a * np.where(x < 0.0, 0.0, b)
            ds += a * np.where(inside, db, 0.0) / fb
            dds += a * np.where(inside, ddb, 0.0) / fb**2
        return s, ds, dds


@dataclass(frozen=True)
class PendingShaper:
    """A shaper named in a scenario but not yet tuned to the structure (:func:`tune`):
    evaluating it is a programming error, so it says so."""

    base: object
    kind: str
    mode: int

    def __call__(self, tau):
        raise RuntimeError("a shaped slew must be tuned (maneuver.shaping.tune) before use")


def tune(slew, structure, source=None):
    """The slew with every :class:`PendingShaper` replaced by a :class:`ShapedLaw` tuned to
    the structure's system modes along it (module docstring); other segments unchanged."""
    from dataclasses import replace

    from modal_db.assembly import assemble
    from modal_db.errors import ScenarioError, asking
    from modal_db.modes import system_modes

    pending = [(j, k) for j, s in enumerate(slew.scripts) for k, seg in enumerate(s.segments)
               if isinstance(seg.law, PendingShaper)]
    if not pending:
        return slew
    base = unshaped(slew)
    scripts = [list(s.segments) for s in slew.scripts]
    cache: dict[bytes, np.ndarray] = {}
    for j, k in pending:
        seg = slew.scripts[j].segments[k]
        law = seg.law
        tk = seg.t0 + seg.T * np.linspace(0.0, 1.0, TUNE_POINTS)
        q = base(tk)[0]
        w = np.abs(law.base(np.linspace(0.0, 1.0, TUNE_POINTS))[2])
        if w.sum() == 0.0:
            w = np.ones_like(w)
        field = f"slew.joints.{slew.scripts[j].joint}[{k}].shaper_mode"
        omegas = []
        for qi in q:
            key = qi.tobytes()
            if key not in cache:
                with asking(source, field):
                    cache[key] = system_modes(assemble(structure, qi), law.mode).omega
            omegas.append(cache[key][law.mode - 1])
        omega = float(np.dot(w, omegas) / w.sum())
        A, t = impulses(law.kind, omega, slew.damping_ratio)
        if t[-1] >= seg.T:
            raise ScenarioError(source, f"slew.joints.{slew.scripts[j].joint}[{k}].duration",
                                f"a move longer than its {law.kind.upper()} shaper "
                                f"({t[-1]:.4g} s for mode {law.mode} at "
                                f"{omega / (2 * math.pi):.4g} Hz)", seg.T)
        scripts[j][k] = replace(seg, law=ShapedLaw(law.base, law.kind, law.mode, omega,
                                                   slew.damping_ratio, seg.T, tuple(A),
                                                   tuple(t)))
    return replace(slew, scripts=tuple(replace(s, segments=tuple(segs))
                                       for s, segs in zip(slew.scripts, scripts)))


def unshaped(slew):
    """The slew with every shaped (or pending) law replaced by its base law."""
    from dataclasses import replace

    def plain(seg):
        if isinstance(seg.law, (ShapedLaw, PendingShaper)):
            return replace(seg, law=seg.law.base)
        return seg
    return replace(slew, scripts=tuple(replace(s, segments=tuple(plain(g) for g in s.segments))
                                       for s in slew.scripts))
