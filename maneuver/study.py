"""The transient study: the paper's Fig. 3 comparison for any scenario.

For each load case of a scenario (a ``[loads.<name>]`` table), the response of one output
(a named point and a direction) is computed by four methods on the same time grid:

* ``system_modes``: superposition of the lowest system modes;
* ``component_modes``: the paper's component-mode Ritz model (:mod:`maneuver.ritz`);
* ``craig_bampton``: Craig-Bampton synthesis;
* ``direct``: HHT-alpha / Newmark integration of the full reduced FE model.

The three modal methods use the exact piecewise-linear update; all methods share one time grid
whose step puts ``steps_per_period`` steps in the period of the highest frequency any modal
method retains and 10 steps in the shortest feature of the load (a pulse's duration), with
every load breakpoint on the grid. Errors are measured against ``direct``.

``[study]`` fields are documented in docs/scenario-format.md; this module validates them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from modal_db.assembly import assemble
from modal_db.errors import ScenarioError, asking
from modal_db.fields import MAX_MODES, MAX_TIME_SAMPLES, Reader
from modal_db.loads import LoadSpec, load_vector, point_map
from modal_db.scenario import Scenario
from modal_db.structure import Structure, build_structure

from .integrators import hht, integrate_modal
from .profiles import Profile
from .ritz import ReducedModel, component_mode_model, craig_bampton_model, ritz, system_mode_model

METHODS = ("system_modes", "component_modes", "craig_bampton", "direct")
#: Up to this size the study also computes the exact all-mode solution to measure how
#: accurate the direct-integration yardstick itself is.
EXACT_LIMIT = 2000


@dataclass(frozen=True)
class StudySpec:
    """Validated ``[study]`` table. Times in s, damping as ratios, angles not involved."""

    duration: float
    output: str
    output_direction: tuple[float, float, float]
    system_modes: int
    component_modes_per_body: int
    craig_bampton_modes_per_body: int
    convergence: tuple[int, ...]
    direct: str
    hht_alpha: float
    steps_per_period: int
    damping_ratio: float
    rayleigh: tuple[float, float]
    reference_peaks_m: Mapping[str, float]
    reference_source: str


def parse_study(rd: Reader, t, scen: Scenario) -> StudySpec:
    """Validate the scenario's ``[study]`` table (required for ``maneuver study``).

    Parameters
    ----------
    rd
        The scenario file's reader.
    t
        The ``[study]`` table as read.
    scen
        The scenario's structure, validated (its points and mode count).
    """
    if not isinstance(t, Mapping):
        raise rd.fail("study", "a [study] table (duration, output, ...)", t)
    p = "study"
    rd.known(t, p, ("duration", "output", "output_direction", "system_modes",
                    "component_modes_per_body", "craig_bampton_modes_per_body", "convergence",
                    "direct", "hht_alpha", "steps_per_period", "damping_ratio", "rayleigh",
                    "reference"))
    points = [pt.name for pt in scen.points]
    output = rd.string(t, "output", p)
    if output not in points:
        raise rd.fail(f"{p}.output", "the name of a point in [points]: " + ", ".join(points),
                      output)
    d = np.array(rd.vector(t, "output_direction", p, nonzero=True))
    zeta = rd.ratio(t, "damping_ratio", p, default=0.0)
    conv = t.get("convergence", [3, 6, 12])
    if (not isinstance(conv, list) or not conv or len(conv) > 20
            or any(isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_MODES
                   for v in conv)):
        raise rd.fail(f"{p}.convergence", f"a list of at most 20 mode counts per body "
                      f"(integers 1 .. {MAX_MODES:,})", conv)
    alpha = rd.number(t, "hht_alpha", p, default=-0.05)
    if not -1.0 / 3.0 <= alpha <= 0.0:
        raise rd.fail(f"{p}.hht_alpha", "a number in [-1/3, 0]", alpha)
    ref = rd.table(t, "reference", p)
    rd.known(ref, f"{p}.reference", ("source", "peaks_m"))
    peaks = rd.table(ref, "peaks_m", f"{p}.reference")
    for k in peaks:
        rd.number(peaks, k, f"{p}.reference.peaks_m", positive=True, unit="m")
    return StudySpec(
        duration=rd.number(t, "duration", p, positive=True, unit="s"),
        output=output, output_direction=tuple(d / np.linalg.norm(d)),
        system_modes=rd.integer(t, "system_modes", p, default=scen.mode_count, minimum=1,
                                maximum=MAX_MODES),
        component_modes_per_body=rd.integer(t, "component_modes_per_body", p, default=3,
                                            minimum=1, maximum=MAX_MODES),
        craig_bampton_modes_per_body=rd.integer(t, "craig_bampton_modes_per_body", p,
                                                default=3, minimum=1, maximum=MAX_MODES),
        convergence=tuple(conv),
        direct=rd.string(t, "direct", p, default="newmark", choices=("newmark", "hht")),
        hht_alpha=alpha,
        steps_per_period=rd.integer(t, "steps_per_period", p, default=20, minimum=4,
                                    maximum=10_000),
        damping_ratio=zeta,
        rayleigh=rd.vector(t, "rayleigh", p, n=2, default=(0.0, 0.0)),
        reference_peaks_m=dict(peaks),
        reference_source=rd.string(ref, "source", f"{p}.reference", default=""))


def load_cases(scen) -> list[tuple[LoadSpec, Profile]]:
    """Each ``[loads.<name>]`` with its profile (both validated when the file was read).

    Parameters
    ----------
    scen
        The scenario, read by :func:`maneuver.scenario.load_scenario`.
    """
    if not scen.loads:
        raise Reader(scen.path).fail("loads", "at least one [loads.<name>] table for a study")
    return [(ld, scen.profiles[ld.name]) for ld in scen.loads]


def _grid_step(dt_max: float, breakpoints: list[float]) -> float:
    """Largest dt <= dt_max that puts every positive breakpoint on the grid (to 1e-9 s)."""
    bps = sorted({round(b, 12) for b in breakpoints if b > 0})
    if not bps:
        return dt_max
    n = max(1, math.ceil(bps[0] / dt_max))
    while n < 10**7:
        dt = bps[0] / n
        if all(abs(b / dt - round(b / dt)) < 1e-6 for b in bps):
            return dt
        n += 1
    return dt_max


def _dominant_frequency(y: np.ndarray, dt: float) -> float:
    """Frequency (Hz) of the largest peak of the Hann-windowed spectrum of y - mean(y)."""
    z = (y - y.mean()) * np.hanning(len(y))
    nfft = 1 << int(math.ceil(math.log2(8 * len(y))))
    spec = np.abs(np.fft.rfft(z, nfft))
    f = np.fft.rfftfreq(nfft, dt)
    spec[0] = 0.0
    return float(f[np.argmax(spec)])


def _modal_response(model: ReducedModel, asm, spec: StudySpec, f: np.ndarray,
                    out: np.ndarray, p_right: np.ndarray, p_left: np.ndarray, dt: float
                    ) -> tuple[np.ndarray, float]:
    a, b = spec.rayleigh
    w = model.omega
    zeta = spec.damping_ratio + a / (2 * w) + b * w / 2  # Rayleigh damping, modal form
    g = model.shapes.T @ f  # modal participation of the load, (k,)
    t0 = time.perf_counter()
    eta, _ = integrate_modal(w, zeta, dt, np.outer(p_right, g), np.outer(p_left, g))
    y = eta @ (out @ model.shapes)
    return y, time.perf_counter() - t0


def _damping_matrix(asm, spec: StudySpec):
    """Rayleigh damping a M + b K, plus modal damping zeta from the complete set of modes
    (C = M Phi diag(2 zeta omega) Phi^T M) when a modal ratio is given."""
    a, b = spec.rayleigh
    C = a * asm.M + b * asm.K
    if spec.damping_ratio > 0:
        if asm.n > 3000:
            raise ValueError("modal damping for direct integration needs the complete set of "
                             "modes; use [study] rayleigh for models above 3000 DOF")
        import scipy.linalg as sla
        lam, V = sla.eigh(asm.K.toarray(), asm.M.toarray())
        MV = asm.M @ V
        C = C + sp.csr_matrix(MV @ np.diag(2 * spec.damping_ratio * np.sqrt(np.maximum(lam, 0)))
                              @ MV.T)
    return C if (a or b or spec.damping_ratio) else None


@dataclass(frozen=True)
class CaseResult:
    """One load case: the time grid and each method's response and metrics."""

    name: str
    t: np.ndarray
    y: Mapping[str, np.ndarray]
    metrics: Mapping[str, Mapping[str, float]]
    convergence: Mapping[int, Mapping[str, float]]


def _first_peak(y: np.ndarray, dt: float, load_end: float, f_dom: float) -> float:
    """Largest |y| before the load's last breakpoint plus 3/4 of a dominant period: the first
    swing, which is what a reader of a short plot sees (undamped multi-mode records can beat
    to larger values later)."""
    n = int(min(len(y), (load_end + 0.75 / max(f_dom, 1e-12)) / dt + 1))
    return float(np.max(np.abs(y[:max(n, 1)])))


def _metrics(y: np.ndarray, yd: np.ndarray | None, dt: float, setup: float, run: float,
             duration: float, size: int, load_end: float) -> dict:
    peak = float(np.max(np.abs(y)))
    f_dom = _dominant_frequency(y, dt)
    m = {"peak_m": peak, "time_of_peak_s": float(np.argmax(np.abs(y)) * dt),
         "first_peak_m": _first_peak(y, dt, load_end, f_dom),
         "dominant_frequency_hz": f_dom, "dofs": int(size),
         "setup_s": setup, "run_s_per_simulated_s": run / duration}
    if yd is not None:
        pd = float(np.max(np.abs(yd)))
        m["peak_error_vs_direct"] = (peak - pd) / pd
        m["rms_error_vs_direct"] = float(np.sqrt(np.mean((y - yd) ** 2)) / pd)
    return m


def run_case(st: Structure, asm, spec: StudySpec, load: LoadSpec, profile: Profile,
             models: Mapping[str, tuple[ReducedModel, float]],
             convergence: tuple[int, ...] | None = None) -> CaseResult:
    """All methods on one load case; ``models`` maps method -> (model, setup seconds);
    ``convergence`` (default: the spec's) lists component-mode counts per body to compare."""
    f = load_vector(st, asm, load)
    out = np.array(spec.output_direction) @ point_map(st, asm, spec.output)[:3]  # (n,)
    # The step resolves the retained frequencies (steps_per_period in the shortest retained
    # period) and the load (10 steps in its shortest feature, e.g. a pulse's duration).
    f_max = max(m.omega.max() for m, _ in models.values()) / (2 * np.pi)
    bps = sorted(set(profile.breakpoints))
    gaps = [b - a for a, b in zip(bps, bps[1:]) if b - a > 0]
    dt_max = min([1.0 / (spec.steps_per_period * f_max)] + [g / 10.0 for g in gaps])
    dt = _grid_step(dt_max, list(profile.breakpoints))
    nt = int(round(spec.duration / dt)) + 1
    if nt > MAX_TIME_SAMPLES:
        raise ScenarioError(st.scenario.path, "study.duration", f"a case of at most "
                            f"{MAX_TIME_SAMPLES:,} time steps (the step is {dt:.3g} s: "
                            f"steps_per_period in the period of {f_max:.4g} Hz and the load's "
                            "features)", f"{nt:.3g} steps")
    t = np.arange(nt) * dt
    p_right, p_left = profile.value(t), profile.value(t, left=True)

    t0 = time.perf_counter()
    C = _damping_matrix(asm, spec)
    alpha = spec.hht_alpha if spec.direct == "hht" else 0.0
    setup_d = time.perf_counter() - t0
    t0 = time.perf_counter()
    yd = hht(asm.M, C, asm.K, f[:, None], p_right[:, None], dt, out[None, :], alpha=alpha,
             profile_left=p_left[:, None]).y[:, 0]
    run_d = time.perf_counter() - t0
    ys = {"direct": yd}
    load_end = max(profile.breakpoints)
    metrics = {"direct": _metrics(yd, None, dt, setup_d, run_d, spec.duration, asm.n,
                                  load_end)}
    if asm.n <= EXACT_LIMIT:
        # The yardstick's own error: superposition of every mode with the exact update is
        # the exact solution of the FE model for this piecewise-linear load.
        ye, _ = _modal_response(ritz("all modes", asm, np.eye(asm.n)), asm, spec, f, out,
                                p_right, p_left, dt)
        pe = float(np.max(np.abs(ye)))
        metrics["direct"]["rms_error_vs_exact"] = float(np.sqrt(np.mean((yd - ye) ** 2)) / pe)
        metrics["direct"]["peak_error_vs_exact"] = float(np.max(np.abs(yd)) / pe - 1)
    for name, (model, setup) in models.items():
        y, run = _modal_response(model, asm, spec, f, out, p_right, p_left, dt)
        ys[name] = y
        metrics[name] = _metrics(y, yd, dt, setup, run, spec.duration, model.basis_size,
                                 load_end)
    conv = {}
    for n in (spec.convergence if convergence is None else convergence):
        model = component_mode_model(st, asm, n)
        y, _ = _modal_response(model, asm, spec, f, out, p_right, p_left, dt)
        conv[n] = {"peak_m": float(np.max(np.abs(y))),
                   "peak_error_vs_direct": float(np.max(np.abs(y)) / np.max(np.abs(yd)) - 1),
                   "rms_error_vs_direct": float(np.sqrt(np.mean((y - yd) ** 2))
                                                / np.max(np.abs(yd)))}
    return CaseResult(load.name, t, ys, metrics, conv)


def run_study(scen) -> tuple[StudySpec, list[CaseResult]]:
    """Build the structure at the file's configuration and run every load case.

    Parameters
    ----------
    scen
        The scenario with its ``[study]``, read by :func:`maneuver.scenario.load_scenario`.
    """
    spec = scen.study
    if spec is None:
        raise Reader(scen.path).fail("study", "a [study] table (duration, output, ...)", None)
    cases = load_cases(scen)
    st = build_structure(scen)
    asm = assemble(st, scen.q0)
    models = {}
    for name, build, field in (
            ("system_modes", lambda: system_mode_model(asm, spec.system_modes),
             "study.system_modes"),
            ("component_modes", lambda: component_mode_model(st, asm,
                                                             spec.component_modes_per_body),
             "study.component_modes_per_body"),
            ("craig_bampton", lambda: craig_bampton_model(st, asm,
                                                          spec.craig_bampton_modes_per_body),
             "study.craig_bampton_modes_per_body")):
        t0 = time.perf_counter()
        with asking(scen.path, field, per_body=name != "system_modes"):
            models[name] = (build(), time.perf_counter() - t0)
    with asking(scen.path, "study.convergence", per_body=True):
        return spec, [run_case(st, asm, spec, ld, prof, models) for ld, prof in cases]


def summary(scen: Scenario, spec: StudySpec, results: list[CaseResult]) -> dict:
    """The JSON summary: ``{"loads": {case: {method: metrics}}, ...}``."""
    return {
        "scenario": str(scen.path), "name": scen.name,
        "output": {"point": spec.output, "direction": list(spec.output_direction)},
        "loads": {r.name: {m: dict(r.metrics[m]) for m in METHODS if m in r.metrics}
                  for r in results},
        "convergence_component_modes": {
            r.name: {str(n): v for n, v in r.convergence.items()} for r in results},
        "dt_s": {r.name: float(r.t[1] - r.t[0]) for r in results},
        "reference_peaks_m": dict(spec.reference_peaks_m),
        "reference_source": spec.reference_source,
        "units": {"peak_m": "m", "rms_error_vs_direct": "fraction of the direct peak",
                  "peak_error_vs_direct": "fraction", "run_s_per_simulated_s":
                  "wall-clock s per simulated s"},
    }


LABELS = {"system_modes": "system modes", "component_modes": "component modes",
          "craig_bampton": "Craig-Bampton", "direct": "direct integration"}


def write_plot(scen: Scenario, spec: StudySpec, results: list[CaseResult], path: Path) -> None:
    """Fig. 3 style: one panel per load case, the four methods overlaid."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 1, figsize=(8, 3.2 * len(results)), squeeze=False)
    styles = {"direct": dict(color="k", lw=2.2), "system_modes": dict(color="C0", ls="--"),
              "component_modes": dict(color="C3", ls="-."), "craig_bampton": dict(color="C2",
                                                                                 ls=":")}
    for ax, r in zip(axes[:, 0], results):
        for m in ("direct", "system_modes", "component_modes", "craig_bampton"):
            ax.plot(r.t, r.y[m], label=LABELS[m], **styles[m])
        ax.set_title(f"{scen.name}: {r.name}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{spec.output} displacement [m]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(scen: Scenario, spec: StudySpec, results: list[CaseResult], plot: str) -> str:
    """Markdown report: peaks, dominant frequencies, errors against direct, costs."""
    d = [float(v) for v in spec.output_direction]
    lines = [f"# Transient study: {scen.name}", "",
             f"Scenario `{scen.path}`. Output: displacement of point `{spec.output}` along "
             f"{d} (base frame). Errors are against direct integration: peak error is "
             "(peak - peak_direct) / peak_direct; RMS error is the RMS of the difference over "
             "the whole record, as a fraction of the direct peak.", "",
             f"![responses]({plot})", ""]
    for r in results:
        dt = r.t[1] - r.t[0]
        lines += [f"## Load case `{r.name}`", "",
                  f"{len(r.t)} samples, dt = {dt:.3g} s, duration {spec.duration:g} s.", "",
                  "| method | basis | peak [m] | first peak [m] | peak err | RMS err / peak | "
                  "dominant f [Hz] | setup [s] | run [s per simulated s] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for m in METHODS:
            x = r.metrics[m]
            pe = f"{100 * x['peak_error_vs_direct']:+.2f} %" if m != "direct" else "-"
            re = f"{100 * x['rms_error_vs_direct']:.2f} %" if m != "direct" else "-"
            lines.append(f"| {LABELS[m]} | {x['dofs']} | {x['peak_m']:.4g} | "
                         f"{x['first_peak_m']:.4g} | {pe} | {re} | "
                         f"{x['dominant_frequency_hz']:.3g} | {x['setup_s']:.3g} | "
                         f"{x['run_s_per_simulated_s']:.3g} |")
        xd = r.metrics["direct"]
        if "rms_error_vs_exact" in xd:
            lines += ["", "Direct integration against the exact solution of the same FE model "
                      "(all modes, exact piecewise-linear update): peak "
                      f"{100 * xd['peak_error_vs_exact']:+.3f} %, RMS "
                      f"{100 * xd['rms_error_vs_exact']:.3f} % of the peak. Differences "
                      "between methods below this are not resolved."]
        if r.name in spec.reference_peaks_m:
            ref = spec.reference_peaks_m[r.name]
            pk = r.metrics["direct"]["peak_m"]
            fp = r.metrics["direct"]["first_peak_m"]
            lines += ["", f"Published peak ({spec.reference_source}): {ref:g} m; direct "
                      f"integration here: {pk:.4g} m over the record ({100 * (pk / ref - 1):+.1f} "
                      f"%), {fp:.4g} m on the first swing ({100 * (fp / ref - 1):+.1f} %)."]
        lines += ["", "Component modes against direct, by modes per body:", "",
                  "| modes per body | peak [m] | peak err | RMS err / peak |", "|---|---|---|---|"]
        for n, c in r.convergence.items():
            lines.append(f"| {n} | {c['peak_m']:.4g} | {100 * c['peak_error_vs_direct']:+.2f} % "
                         f"| {100 * c['rms_error_vs_direct']:.2f} % |")
        lines.append("")
    return "\n".join(lines)
