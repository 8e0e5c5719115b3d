"""The transient study: the reduced models against each other, against direct integration and
against the paper's Section III figures."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver_main
from maneuver.integrators import hht
from maneuver.ritz import component_mode_model, craig_bampton_model, ritz, system_mode_model
from maneuver.scenario import parse_scenario
from maneuver.study import load_cases, run_case
from modal_db.assembly import assemble
from modal_db.loads import load_vector, point_map
from modal_db.structure import build_structure

CASE = {c: SCENARIOS / "paper" / f"l_beam_case{c}.toml" for c in (1, 2, 3)}


def _setup(c, **study):
    data = tomllib.loads(CASE[c].read_text())
    data["study"].update(study)
    scen = parse_scenario(data, CASE[c])
    st = build_structure(scen)
    return scen, st, assemble(st, scen.q0)


@pytest.mark.parametrize("build", [craig_bampton_model, component_mode_model])
def test_ritz_models_converge_to_system_modes_from_above(build):
    scen, st, asm = _setup(3)
    exact = system_mode_model(asm, 6).omega
    errs = []
    for n in (1, 2, 3, 6, 12):
        w = build(st, asm, n).omega[:6] if n > 1 else build(st, asm, n).omega
        k = min(6, len(w))
        # Rayleigh-Ritz: each Ritz frequency bounds the exact one from above (Poincare).
        assert np.all(w[:k] >= exact[:k] * (1 - 1e-10))
        errs.append(np.max(w[:k] / exact[:k] - 1))
    assert all(b <= a + 1e-12 for a, b in zip(errs[1:], errs[2:]))  # monotone from n = 2
    assert errs[-1] < 1e-3


def test_superposition_of_all_modes_equals_direct_integration():
    # All 48 modes, each integrated with the same Newmark rule as the direct solution: equal to
    # round-off, since Newmark commutes with the modal transformation.
    scen, st, asm = _setup(2)
    full = ritz("all", asm, np.eye(asm.n))
    (load, prof), _ = load_cases(scen)
    f = load_vector(st, asm, load)
    out = point_map(st, asm, "tip")[0]
    dt = 1e-3
    t = np.arange(0.0, 2.0, dt)
    p, pl = prof.value(t)[:, None], prof.value(t, left=True)[:, None]
    yd = hht(asm.M, None, asm.K, f[:, None], p, dt, out[None, :], profile_left=pl).y[:, 0]
    ym = np.zeros_like(yd)
    import scipy.sparse as sp
    for i in range(asm.n):
        phi = full.shapes[:, i]
        r = hht(sp.csr_matrix([[1.0]]), None, sp.csr_matrix([[full.omega[i] ** 2]]),
                np.array([[phi @ f]]), p, dt, np.array([[out @ phi]]), profile_left=pl)
        ym += r.y[:, 0]
    assert np.abs(ym - yd).max() <= 1e-6 * np.abs(yd).max()


@pytest.fixture(scope="module")
def six_mode_cases():
    """``get(c)``: load name -> the study of case c with six system modes against direct
    integration (:func:`maneuver.study.run_case`) over 12, 4 or 2 s, computed once for the
    tests that read it (case 2's serves the paper's peaks too)."""
    runs = {}

    def get(c):
        if c not in runs:
            scen, st, asm = _setup(c, duration={1: 12.0, 2: 4.0, 3: 2.0}[c])
            spec = scen.study
            models = {"system_modes": (system_mode_model(asm, 6), 0.0)}
            runs[c] = {load.name: run_case(st, asm, spec, load, prof, models, convergence=())
                       for load, prof in load_cases(scen)}
        return runs[c]
    return get


@pytest.mark.parametrize("c", [1, 2, 3])
def test_six_system_modes_against_direct_integration(c, six_mode_cases):
    # Issue bounds: peak within 2 %, RMS error at most 3 % of the peak. The direct step puts
    # 20 steps in the 6th mode's period (period error of Newmark there ~0.8 %, far less on
    # the modes that carry the tip response).
    for name, r in six_mode_cases(c).items():
        m = r.metrics["system_modes"]
        assert abs(m["peak_error_vs_direct"]) <= 0.02, (c, name, m)
        assert m["rms_error_vs_direct"] <= 0.03, (c, name, m)


def test_case2_peaks_against_the_paper(six_mode_cases):
    # Paper, Sec. III: 0.04 m (impulse) and 0.12 m (ramp), read off Fig. 3; issue bounds 20 %
    # and 25 % under the shipped reading of the ramp (held after 2 s). Direct integration
    # over 4 s, the run of test_six_system_modes_against_direct_integration[2].
    peaks = {name: r.metrics["direct"]["peak_m"] for name, r in six_mode_cases(2).items()}
    assert set(peaks) == {"impulse", "ramp"}
    assert peaks["impulse"] == pytest.approx(0.04, rel=0.20)
    assert peaks["ramp"] == pytest.approx(0.12, rel=0.25)


def test_study_command_writes_plot_report_and_json(tmp_path, capsys):
    data = CASE[3].read_text().replace("duration = 5.0", "duration = 0.5").replace(
        "convergence = [3, 6, 12]", "convergence = [3]")
    p = tmp_path / "case3.toml"
    p.write_text(data)
    j = tmp_path / "s.json"
    assert maneuver_main(["study", str(p), "-o", str(tmp_path / "out"), "--json", str(j)]) == 0
    s = json.loads(j.read_text())
    for case in ("impulse", "ramp"):
        for m in ("system_modes", "component_modes", "craig_bampton", "direct"):
            assert s["loads"][case][m]["peak_m"] > 0
        assert "rms_error_vs_direct" in s["loads"][case]["system_modes"]
    assert (tmp_path / "out" / "responses.png").stat().st_size > 10_000
    rep = (tmp_path / "out" / "report.md").read_text()
    assert "| direct integration |" in rep and "run [s per simulated s]" in rep
    assert "report:" in capsys.readouterr().out


@pytest.mark.parametrize("edit,field", [
    (lambda s: s.replace('output = "tip"', 'output = "nose"'), "study.output"),
    (lambda s: s.replace('type = "impulse"', 'type = "spike"'), "loads.impulse.profile.type"),
    (lambda s: s.replace("duration = 0.01", "duration = -0.01"),
     "loads.impulse.profile.duration"),
    (lambda s: s.replace("convergence = [3, 6, 12]", "convergence = [0]"), "study.convergence"),
    (lambda s: s.replace('point = "tip"', 'point = "nose"', 1), "loads.impulse.point"),
    (lambda s: s[:s.index("[study]")], "study"),
])
def test_bad_study_input_one_line(tmp_path, capsys, edit, field):
    p = tmp_path / "bad.toml"
    p.write_text(edit(CASE[2].read_text()))
    assert maneuver_main(["study", str(p), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(p) in err and field in err and "expected" in err
    assert not (tmp_path / "summary.json").exists()


def _impulse_study(c, convergence=()):
    scen, st, asm = _setup(c)
    spec = scen.study
    # The study's own models, so that the shared time grid (and the direct reference's
    # accuracy) is the study's.
    models = {"system_modes": (system_mode_model(asm, 6), 0.0),
              "component_modes": (component_mode_model(st, asm, 3), 0.0),
              "craig_bampton": (craig_bampton_model(st, asm, 3), 0.0)}
    (load, prof), _ = load_cases(scen)
    # The convergence models do not enter the time step (only ``models`` do), so a case run
    # without them has the same component-mode error.
    return run_case(st, asm, spec, load, prof, models, convergence=convergence)


@pytest.mark.slow
def test_component_mode_error_across_cases_and_its_convergence():
    # What docs/paper.md reports about the paper's claims, held here: with 3 modes per body the
    # component-mode error is largest in case 3 (close frequencies), at least twice cases 1
    # and 2; and a correct Ritz model converges: 6 and 12 modes per body bring it under 2 %
    # and 1 % RMS, far from the paper's "about 50 % low" with 6.
    r = {c: _impulse_study(c, (6, 12) if c == 3 else ()) for c in (1, 2, 3)}
    rms = {c: r[c].metrics["component_modes"]["rms_error_vs_direct"] for c in r}
    assert rms[3] > 2 * max(rms[1], rms[2]), rms
    conv = r[3].convergence
    assert conv[6]["rms_error_vs_direct"] < 0.02 and conv[12]["rms_error_vs_direct"] < 0.01
    assert abs(conv[6]["peak_error_vs_direct"]) < 0.02
