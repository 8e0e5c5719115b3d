"""The grid part of the error estimate, and the database refined along a slew.

The estimate (maneuver.grid_error) is held against what it estimates, measured without it:
the same slew on the same time samples on a database four times finer along the axes the
slew moves (the reference of the interpolation error alone; its own error is of order
1/4^p of the coarse one's, p ~ 2.7). The variants are what a user would make of the shipped
scenarios - payloads moved, made heavier and lighter, a stiffness ratio changed, grids
coarsened - not the shipped files alone: the two-link arm (the shoulder only turns the
structure, so its variants keep the elbow axis alone, except the two-axis case) and the
L-beam unfold at two rates.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import maneuver.run as run_module
from maneuver.method_system_modes import system_modes_motion
from maneuver.plan import make_plan
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.subgrid import coarsened, every_other

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
QUIET = dict(log=None, fps=0)

# The two-link arm with its payload's centre of mass moved 5 cm onto the arm's tip, the
# variant the estimate was first asked about.
TIP = (r"center_of_mass = \[0.05", "center_of_mass = [0.0")
ONE_AXIS = (r"\[database.joints.shoulder\]\nfrom_deg = 0.0\nto_deg = 90.0\nstep_deg = 30.0\n",
            "")


def _variant(tmp: Path, base: str, tag: str, subs, fine: int = 4,
             only: str = "") -> tuple[Path, Path]:
    """The scenario with ``subs`` (regex, replacement) applied, and its copy with every
    ``step_deg`` (after the text ``only``, if given) divided by ``fine``."""
    text = (SCENARIOS / base).read_text()
    for a, b in subs:
        assert re.search(a, text, flags=re.M), a
        text = re.sub(a, b, text, flags=re.M)
    cut = text.index(only) if only else 0
    finer = text[:cut] + re.sub(r"step_deg = ([0-9.]+)",
                                lambda m: f"step_deg = {float(m[1]) / fine:g}", text[cut:])
    p, pf = tmp / f"{tag}.toml", tmp / f"{tag}_fine.toml"
    p.write_text(text)
    pf.write_text(finer)
    for q in (p, pf):
        build_database(q, q.with_suffix(".db.h5"), workers=2, progress=False)
    return p, pf


def _peak_difference(u: dict, ref: dict) -> float:
    """max over points and time of |u - ref| / the point's peak |ref|."""
    return max(float(np.linalg.norm(u[n] - ref[n], axis=1).max()
                     / np.linalg.norm(ref[n], axis=1).max()) for n in ref)


def _measured(p: Path, pf: Path):
    """(the run on p's database with its estimate, the grid error it makes): the same
    slew on the same time samples on the finer database (the plan's database swapped; no
    public entry runs a slew on another database's time samples)."""
    scen = load_scenario(p)
    plan = make_plan(scen, "system-modes", str(p.with_suffix(".db.h5")), lambda m: None, 0,
                     None)
    run = system_modes_motion(plan, lambda m: None, 0, None, None)
    plan.db = open_database(pf.with_suffix(".db.h5"))
    ref = system_modes_motion(plan, lambda m: None, 0, None, None)
    return run, _peak_difference(run.elastic, ref.elastic)


# Variant -> (base scenario, substitutions). The divisor of the estimate was chosen on the
# payload, softer-outer-link and unfold variants; the lighter payload, the stiffer inner
# link and the payload moved back were held out (1.20 and 0.58 when first run).
FAMILY = {
    "arm-tip-e20": ("two_link_arm.toml", [TIP, ONE_AXIS, (r"step_deg = 10.0",
                                                          "step_deg = 20.0")]),
    "arm-tip-e30": ("two_link_arm.toml", [TIP, ONE_AXIS, (r"step_deg = 10.0",
                                                          "step_deg = 30.0")]),
    "arm-heavy-e20": ("two_link_arm.toml", [ONE_AXIS, (r"^mass = 2.0", "mass = 6.0"),
                                            (r"step_deg = 10.0", "step_deg = 20.0")]),
    "arm-light-e20": ("two_link_arm.toml", [ONE_AXIS, (r"^mass = 2.0", "mass = 0.5"),
                                            (r"step_deg = 10.0", "step_deg = 20.0")]),
    "arm-soft-outer-e20": ("two_link_arm.toml", [
        ONE_AXIS, (r"(\[bodies.link2\][^\[]*youngs_modulus = )70.0e9", r"\g<1>17.5e9"),
        (r"step_deg = 10.0", "step_deg = 20.0")]),
    "arm-stiff-inner-e20": ("two_link_arm.toml", [
        ONE_AXIS, (r"(\[bodies.link1\][^\[]*youngs_modulus = )70.0e9", r"\g<1>280.0e9"),
        (r"step_deg = 10.0", "step_deg = 20.0")]),
    "arm-back-e20": ("two_link_arm.toml", [
        ONE_AXIS, (r"center_of_mass = \[0.05", "center_of_mass = [-0.05"),
        (r"step_deg = 10.0", "step_deg = 20.0")]),
    "unfold-15": ("l_beam_unfold.toml", [(r"step_deg = 5.0", "step_deg = 15.0")]),
    "unfold-fast-10": ("l_beam_unfold_fast.toml", [(r"step_deg = 5.0", "step_deg = 10.0")]),
}


@pytest.mark.parametrize("tag", sorted(FAMILY))
def test_grid_estimate_within_a_factor_two_of_the_grid_error(tmp_path, tag):
    # The acceptance rule: within a factor 2 of the measured error wherever that is
    # >= 0.2 % of the peak; never a grid warning below half the tolerance. The factors
    # achieved when the divisor 5.5 was chosen (maneuver.grid_error): 0.56 (the softer
    # outer link, whose grid error converges slowest) to 1.95 (the heavy payload).
    base, subs = FAMILY[tag]
    p, pf = _variant(tmp_path, base, tag, subs)
    run, err = _measured(p, pf)
    est = float(run.monitor["estimate_grid"].max())
    print(f"{tag}: grid error {err:.4%}, estimate {est:.4%} ({est / err:.2f})")
    if err >= 0.002:
        assert 0.5 <= est / err <= 2.0, (est, err)
    else:
        assert est <= 0.005, (est, err)  # half the default 1 % tolerance: no grid warning
    # The total holds its other parts on top: the grid part is in it.
    assert run.monitor["error_estimate"].max() >= est


def test_coarsened_view_equals_the_database_built_on_the_coarse_grid(tmp_path):
    # Every other value of the unfold's 5 deg axis is the 10 deg grid: the coarse view's
    # points are the stored ones (bitwise those of a 10 deg build when written; a warm
    # start from other neighbours may stop anywhere within the solver's residual test, of
    # order 1e-6 on the maps, hence the bound), and its chained overlaps C_ab C_bc
    # equal the overlaps a 10 deg build computes from the shapes, to what the resolution
    # of the identity over the 8 stored modes leaves out.
    fine, coarse_p = tmp_path / "u5.toml", tmp_path / "u10.toml"
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    fine.write_text(text)
    coarse_p.write_text(text.replace("step_deg = 5.0", "step_deg = 10.0"))
    for q in (fine, coarse_p):
        build_database(q, q.with_suffix(".db.h5"), workers=2, progress=False)
    db5 = open_database(fine.with_suffix(".db.h5"))
    db10 = open_database(coarse_p.with_suffix(".db.h5"))
    view = coarsened(db5, (every_other(len(db5.axes[0])),))
    assert np.array_equal(view.axes[0], db10.axes[0])
    for name in ("omega", "point_maps", "rigid_influence", "load_maps"):
        x, y = view.data[name], db10.data[name]
        assert np.abs(x - y).max() <= 1e-6 * np.abs(y).max(), name
    gap = np.abs(view.overlaps - db10.overlaps).max()
    print(f"chained overlaps against computed ones: {gap:.2e}")
    assert gap <= 2e-3  # 9.7e-4 achieved


def test_refinement_along_the_slew_meets_the_tolerance_with_half_the_points(tmp_path):
    # The two-link arm with its payload's centre at the tip on a two-axis grid whose elbow
    # axis is three times too coarse (30 deg): --tolerance 0.001 refines only the cells the
    # slew needs. The shoulder only turns the structure, so it gets no point; the run lands
    # within the tolerance's reach of a grid eight times finer (on the elbow: the shoulder's
    # grid cannot change modes that do not depend on it; finer than any level the
    # refinement makes, so the two never coincide), with at most half the points of the
    # grid four times finer on both axes.
    p, pf = _variant(tmp_path, "two_link_arm.toml", "arm",
                     [TIP, (r"step_deg = 10.0", "step_deg = 30.0")], fine=8,
                     only="[database.joints.elbow]")
    db = p.with_suffix(".db.h5")
    before = open_database(db).shape
    scen = load_scenario(p)
    r = run_module.run_slew(scen, "system-modes", str(db), tolerance=0.001, **QUIET)
    after = open_database(db).shape
    print(r.attrs["refinement"], before, after)
    assert r.monitor["estimate_grid"].max() <= 0.001
    assert after[0] == before[0]  # the shoulder: no share, no points
    uniform = np.prod([4 * (n - 1) + 1 for n in before])
    assert np.prod(after) <= uniform / 2
    plan = make_plan(scen, "system-modes", str(db), lambda m: None, 0, None)
    run = system_modes_motion(plan, lambda m: None, 0, None, None)
    plan.db = open_database(pf.with_suffix(".db.h5"))
    ref = system_modes_motion(plan, lambda m: None, 0, None, None)
    err = _peak_difference(run.elastic, ref.elastic)
    print(f"refined run against the 8x grid: {err:.4%}")
    assert err <= 0.0015
    # Once refined, the same request needs nothing: the file is not touched.
    data = db.read_bytes()
    again = run_module.run_slew(scen, "system-modes", str(db), tolerance=0.001, **QUIET)
    assert again.attrs["refinement"] == "none needed"
    assert db.read_bytes() == data


def test_tolerance_option_refused_where_it_cannot_refine(tmp_path):
    p = Path(shutil.copy(SCENARIOS / "two_link_arm.toml", tmp_path / "arm.toml"))
    scen = load_scenario(p)
    from modal_db.errors import ScenarioError
    for method, tol in (("direct", 0.001), ("system-modes", 0.0), ("system-modes", 1.5),
                        ("system-modes", float("nan"))):
        with pytest.raises(ScenarioError, match="--tolerance"):
            run_module.run_slew(scen, method, str(tmp_path / "none.db.h5"), tolerance=tol,
                                **QUIET)
    assert not (tmp_path / "none.db.h5").exists()


# Variant -> (base, the [database] modes line it keeps, the one of its wide reference).
TRUNCATED = {
    "unfold-2-modes": ("l_beam_unfold.toml", "modes = 6\nguard = 2", "modes = 2\nguard = 2",
                       "modes = 14\nguard = 2"),
    "unfold-fast-2-modes": ("l_beam_unfold_fast.toml", "modes = 6\nguard = 2",
                            "modes = 2\nguard = 2", "modes = 14\nguard = 2"),
    "arm-1-mode": ("two_link_arm.toml", "modes = 4\nguard = 2", "modes = 1\nguard = 2",
                   "modes = 12\nguard = 2"),
}


@pytest.mark.parametrize("tag", sorted(TRUNCATED))
def test_modes_part_within_a_factor_two_of_the_truncation_error(tmp_path, tag):
    # The modes part (the guard modes' response, each alone) against what truncating costs,
    # measured without it: the same slew on the same samples with 8 or more modes more.
    # Achieved when written: 0.96 (unfold, 2 modes: 1.06 % measured), 1.00 (arm, 1 mode:
    # 5.4 %), 0.57 (fast unfold, 2 modes: 0.79 %; the guard modes' coupling, left out, is
    # larger at the higher rate).
    base, shipped, kept, wide = TRUNCATED[tag]
    text = (SCENARIOS / base).read_text()
    assert shipped in text
    p, pw = tmp_path / f"{tag}.toml", tmp_path / f"{tag}_wide.toml"
    p.write_text(text.replace(shipped, kept))
    pw.write_text(text.replace(shipped, wide))
    for q in (p, pw):
        build_database(q, q.with_suffix(".db.h5"), workers=2, progress=False)
    run, err = _measured(p, pw)
    est = float(run.monitor["estimate_modes"].max())
    print(f"{tag}: truncation error {err:.4%}, estimate {est:.4%} ({est / err:.2f})")
    assert err >= 0.002  # a case where truncation matters
    assert 0.5 <= est / err <= 2.0, (est, err)


def test_a_bisection_chosen_before_another_run_refined_is_not_applied_twice(tmp_path):
    # Two runs that chose the same intervals: the second, finding them bisected already,
    # adds nothing (the grid keeps distinct values) and leaves the file as it was.
    from modal_db.refine import Interval
    p = Path(shutil.copy(SCENARIOS / "l_beam_unfold.toml", tmp_path / "u.toml"))
    db = tmp_path / "u.db.h5"
    build_database(p, db, workers=1, progress=False)
    axis = open_database(db).axes[0]
    ivs = (Interval("elbow", 0, float(axis[2]), float(axis[3]), 1.0, 0.0, ()),)
    first = build_database(p, db, workers=1, progress=False, bisect=ivs)
    assert len(first.rounds) == 1 and len(open_database(db).axes[0]) == len(axis) + 1
    data = db.read_bytes()
    second = build_database(p, db, workers=1, progress=False, bisect=ivs)
    assert second.rounds == () and db.read_bytes() == data
