"""The printed error estimate against Exudyn, on variants a user makes of the shipped
scenarios: does the figure ``maneuver run`` prints cover the error measured without the
reduced model?

Two variants of the family of ``benchmarks/estimate_against_exudyn.py`` (which runs all of it
at a converged engine mesh, by hand, too slow for the suite), each run once by
``maneuver run`` (its summary line read) and once by the engine at a cheap setting:

* the two-link arm with its payload's centre moved 5 cm onto the tip and its elbow grid
  coarsened to 30 deg (the grid part dominates);
* the fast unfold (rate ratio 0.3) on a 10 deg grid (the outputs' kinematics beyond second
  order dominates; the mesh and grid parts are small).

Measured as the benchmark does: max over the points and time of |u - u_engine| over the
engine's peak, the engine's record interpolated onto the run's samples. The engine is run
cheaply (a coarser mesh or a longer step than the benchmark's), so its own error is carried
as a margin: with e_c the error against the cheap run and d the cheap run's distance from a
converged one (measured once, below), the error against the converged engine is at most
e_c + d (triangle inequality), and the estimate is held to cover that.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from maneuver.cli import main as maneuver_main
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
TIP = (r"center_of_mass = \[0.05", "center_of_mass = [0.0")
ONE_AXIS = (r"\[database.joints.shoulder\]\nfrom_deg = 0.0\nto_deg = 90.0\nstep_deg = 30.0\n",
            "")

# tag -> (shipped scenario, substitutions, the engine's settings, d: the engine's own error
# at them, a bound on what was measured against the benchmark's converged run).
VARIANTS = {
    # Engine: 8 beam elements a link (one per FE element) and a 0.5 ms step, 4 s (the
    # engine's wall time, machine loaded); against 64 elements a link at the default 0.118 ms
    # step (105 s), 0.283 % of the peak (this mesh at the default step: 0.46 %).
    "arm-tip-e30": ("two_link_arm.toml",
                    [TIP, ONE_AXIS, (r"step_deg = 10.0", "step_deg = 30.0")],
                    dict(split=1, step=5e-4), 0.003),
    # Engine: 32 elements a link (4 per FE element) and a 2 ms step, 5 s likewise; against 64
    # elements at 1 ms (15 s), 0.121 % of the peak (16 elements at 1 ms: 0.64 %, too far).
    "unfold-fast-10": ("l_beam_unfold_fast.toml", [(r"step_deg = 5.0", "step_deg = 10.0")],
                       dict(split=4, step=2e-3), 0.0015),
}


def _variant(base: str, subs) -> str:
    text = (SCENARIOS / base).read_text()
    for a, b in subs:
        assert re.search(a, text, flags=re.M), a
        text = re.sub(a, b, text, flags=re.M)
    return text


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def measured(request, tmp_path_factory):
    """(tag, the printed estimate, the error against the engine, d), each variant's engine
    run once for the module."""
    tag = request.param
    base, subs, engine, own = VARIANTS[tag]
    d = tmp_path_factory.mktemp(tag)
    p = d / f"{tag}.toml"
    p.write_text(_variant(base, subs))
    build_database(p, d / f"{tag}.db.h5", progress=False)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert maneuver_main(["run", str(p), "-o", str(d / "r.h5"), "--fps", "0"]) == 0
    line = [x for x in out.getvalue().splitlines() if "error estimate:" in x][0]
    printed = float(re.search(r"error estimate: ([0-9.e+-]+) % of the peak", line)[1]) / 100
    ex = run_slew(load_scenario(p), "exudyn", log=None, fps=0, engine_options=engine)
    err = 0.0
    with h5py.File(d / "r.h5", "r") as f:
        t = f["t"][()]
        for name, ref in ex.elastic.items():
            u = f[f"outputs/{name}/elastic_displacement"][()]
            ref = np.column_stack([np.interp(t, ex.t, ref[:, i]) for i in range(3)])
            err = max(err, float(np.linalg.norm(u - ref, axis=1).max()
                                 / np.linalg.norm(ref, axis=1).max()))
    print(f"{tag}: printed estimate {printed:.3%}, against the engine {err:.3%} "
          f"(+ its own {own:.2%}), ratio {printed / err:.2f}")
    return tag, printed, err, own


def test_printed_estimate_covers_the_error_against_exudyn(measured):
    # Achieved when written (printed estimate, error against the cheap engine, against the
    # converged one of the benchmark): arm-tip-e30 2.10 %, 1.384 %, 1.479 % (ratio 1.52 to
    # the cheap run, 1.42 to the converged); unfold-fast-10 1.58 %, 1.343 %, 1.317 % (1.17,
    # 1.20).
    tag, printed, err, own = measured
    assert err >= 0.002, tag  # an error the acceptance rule judges (>= 0.2 % of the peak)
    # Covers it: the error against a converged engine is at most err + own.
    assert printed >= err + own, (tag, printed, err, own)
    # And not absurdly above it: within the acceptance rule's factor 2 (of the error against
    # the cheap run; against the converged one the ratios are 1.42 and 1.20).
    assert printed <= 2.0 * err, (tag, printed, err)
