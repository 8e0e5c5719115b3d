"""The FE mesh part of the error estimate (maneuver.mesh_error), held against what it
estimates, measured without it.

* Its frequencies, against Euler-Bernoulli's closed form: the L-beam made one uniform
  cantilever (both links alike, straight), meshed with one element per link, where the
  first two bending frequencies are off by 0.0x-1.x %: one level of refinement moves them by
  (1 - 2^-4) of their error if the mesh converges as h^4.
* Its propagation to the response: the same slew on the same time samples on a database of
  the same grid meshed eight times finer (its own mesh error ~8^-4 of the coarse one's).
* The refined mesh's maps kept beside the database (``FILE.mesh.npz``): a run that reads them
  gives the part bit for bit as one that solves them, and solves nothing; a file torn, of
  another structure or of another scenario is not read.
"""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np
import pytest

import maneuver.mesh_error as mesh_module
import maneuver.run as run_module
from maneuver.cli import main as maneuver_main
from maneuver.mesh_error import MAPS, PAIRS, align, refined_scenario, solve_maps
from maneuver.method_system_modes import system_modes_motion
from maneuver.plan import make_plan
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.structure import build_structure

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
# Euler-Bernoulli cantilever: beta_n L (Blevins, Formulas for Natural Frequency and Mode
# Shape, table 8-1).
BETA_L = (1.875104069, 4.694091133)


def _meshed(text: str, elements: int) -> str:
    return re.sub(r"elements = \d+", f"elements = {elements}", text)


def test_refinement_moves_the_frequencies_by_their_error(tmp_path):
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    text = text.replace("youngs_modulus = 2.0e5", "youngs_modulus = 2.0e7")
    text = text.replace('theory = "rayleigh"', 'theory = "euler-bernoulli"')
    p = tmp_path / "cantilever.toml"
    p.write_text(_meshed(text, 1))
    scen = load_scenario(p)
    q = np.zeros(1)  # straight: one cantilever of 20 m
    coarse = solve_maps(build_structure(scen), q, 4)
    fine = align(coarse, solve_maps(build_structure(refined_scenario(scen)[0]), q, 6))
    L, EI, rhoA = 20.0, 2.0e7 * 1.0, 3.75 * 3.5
    bending = [i for i in range(4) if np.abs(coarse["point_maps"][0, 1, i]) > 0][:2]
    for n, i in enumerate(bending):
        exact = BETA_L[n] ** 2 * np.sqrt(EI / (rhoA * L ** 4))
        error = coarse["omega"][i] / exact - 1.0
        change = 1.0 - fine["omega"][i] / coarse["omega"][i]
        print(f"bending mode {n + 1}: error {error:.3e}, change on refinement {change:.3e}")
        assert error > 1e-4  # a mesh too coarse to be exact
        # The h^4 limit: change / error = 15/16; one element per link is not in it yet,
        # the factor 2 of the estimate is what it is held to.
        assert 0.5 <= change / error <= 2.0, (change, error)


def test_a_fine_mesh_matches_its_refinement_mode_for_mode(tmp_path):
    # The two-link arm with a light payload, one element count short of converged (8 a
    # link): one level of refinement must move every map by little at every grid point. A
    # mismatched mode or sign moves it by O(1): the straight arm's modes 3 and 4 were
    # matched to the finer mesh's 5 and 6 on their maps alone, and mode 4's sign was set by
    # the round-off of its in-plane velocity influence (1.48 of the point maps, a mesh part
    # of 0.51 % where it is 0.003 %). Achieved: 1.2e-4, the finer mesh's own change.
    text = (SCENARIOS / "two_link_arm.toml").read_text()
    text = re.sub(r"\[database.joints.shoulder\]\nfrom_deg = 0.0\nto_deg = 90.0\n"
                  r"step_deg = 30.0\n", "", text)
    text = re.sub(r"^mass = 2.0", "mass = 0.5", text, flags=re.M).replace("step_deg = 10.0",
                                                                          "step_deg = 20.0")
    p = tmp_path / "arm.toml"
    p.write_text(text)
    build_database(p, tmp_path / "arm.db.h5", workers=1, progress=False)
    scen = load_scenario(p)
    db = open_database(tmp_path / "arm.db.h5", scen)
    st = build_structure(refined_scenario(scen)[0])
    worst = 0.0
    for i in range(len(db.q)):
        here = {n: db.data[n][i] for n in MAPS + PAIRS}
        fine = align(here, solve_maps(st, db.q[i], db.modes + 2))
        for n in ("omega", "point_maps", "rigid_influence", "base_influence"):
            worst = max(worst, float(np.linalg.norm(fine[n] - here[n])
                                     / np.linalg.norm(here[n])))
    print(f"largest relative change of a map on refinement: {worst:.2e}")
    assert worst <= 1e-3  # 1.2e-4 achieved; a mismatch is O(1)


CASES = {"unfold-2-elements": ("l_beam_unfold.toml", 2, 16),
         "unfold-fast-2-elements": ("l_beam_unfold_fast.toml", 2, 16)}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """tag -> (coarse scenario, its 8x finer twin), databases built."""
    base = tmp_path_factory.mktemp("mesh")
    out = {}
    for tag, (name, coarse, fine) in CASES.items():
        text = (SCENARIOS / name).read_text()
        pc, pf = base / f"{tag}.toml", base / f"{tag}_fine.toml"
        pc.write_text(_meshed(text, coarse))
        pf.write_text(_meshed(text, fine))
        for q in (pc, pf):
            build_database(q, q.with_suffix(".db.h5"), workers=1, progress=False)
        out[tag] = (pc, pf)
    return out


@pytest.mark.parametrize("tag", sorted(CASES))
def test_mesh_part_within_a_factor_two_of_the_mesh_error(built, tag):
    # The acceptance rule: within a factor 2 wherever the error is >= 0.2 % of the peak.
    # Achieved when written: 1.00 (unfold, 0.248 % measured), 1.05 (fast unfold, 0.786 %);
    # off the test, the two-link arm at one element a link: 0.89 (0.143 %).
    pc, pf = built[tag]
    plan = make_plan(load_scenario(pc), "system-modes", str(pc.with_suffix(".db.h5")),
                     lambda m: None, 0, None)
    run = system_modes_motion(plan, lambda m: None, 0, None, None)
    plan.db = open_database(pf.with_suffix(".db.h5"))
    ref = system_modes_motion(plan, lambda m: None, 0, None, None)
    err = max(float(np.linalg.norm(run.elastic[n] - ref.elastic[n], axis=1).max()
                    / np.linalg.norm(ref.elastic[n], axis=1).max()) for n in ref.elastic)
    est = float(run.monitor["estimate_mesh"].max())
    print(f"{tag}: mesh error {err:.4%}, estimate {est:.4%} ({est / err:.2f})")
    assert err >= 0.002  # a mesh too coarse by the acceptance rule's measure
    assert 0.5 <= est / err <= 2.0, (est, err)
    assert run.monitor["error_estimate"].max() >= est  # in the total


def test_summary_and_results_carry_the_mesh_part(built, tmp_path, capsys):
    pc, _ = built["unfold-2-elements"]
    out = tmp_path / "r.h5"
    assert maneuver_main(["run", str(pc), "-o", str(out), "--fps", "0"]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if "error estimate" in x][0]
    with h5py.File(out, "r") as f:
        mesh = f["monitor/estimate_mesh"][()]
        covers = f.attrs["mesh_estimate"]
    printed = float(re.search(r"the FE mesh ([0-9.e+-]+) %", line)[1])
    assert abs(printed - 100 * mesh.max()) <= 5e-3 * printed  # printed to 3 digits
    assert "not the beam theory" in line and "not the FE mesh" not in line
    assert "B1, B2" in covers


def _mesh_part(scenario: Path, db: Path) -> np.ndarray:
    run = run_module.run_slew(load_scenario(scenario), "system-modes", str(db), log=None, fps=0)
    return run.monitor["estimate_mesh"]


def test_kept_maps_give_the_part_bit_for_bit(built, tmp_path, monkeypatch):
    # The reference is the part solved with nothing kept (no file yet); a kept file must
    # change nothing of it, to the last bit (float64 maps written and read back, the
    # matching redone on them), and a file that is torn or belongs to another database or
    # scenario must not be read.
    pc, _ = built["unfold-2-elements"]
    db = tmp_path / "u.db.h5"
    db.write_bytes(pc.with_suffix(".db.h5").read_bytes())
    kept = db.with_name(db.name + mesh_module.CACHE_SUFFIX)
    real, solves = mesh_module.solve_maps, []

    def counted(*a):
        solves.append(a[1])
        return real(*a)

    monkeypatch.setattr(mesh_module, "solve_maps", counted)
    solved = _mesh_part(pc, db)
    assert len(solves) == 2 and kept.exists()  # mesh_error.CONFIGURATIONS points, kept
    assert not list(tmp_path.glob("*.partial"))
    key = _key(pc, db)
    maps = mesh_module.read_kept(kept, key)
    assert len(maps) == 2
    solves.clear()
    assert np.array_equal(_mesh_part(pc, db), solved) and not solves  # read, not solved
    good = kept.read_bytes()
    # torn (cut anywhere: a zip's directory or a member's CRC fails), or kept under another
    # key: solved again, the same figures, the file rewritten whole under its own key
    for bad in (good[: len(good) // 2], good[:-1], b""):
        kept.write_bytes(bad)
        assert np.array_equal(_mesh_part(pc, db), solved) and len(solves) == 2
        assert kept.read_bytes() == good
        solves.clear()
    for key_, bad in (("another structure", maps),  # the key of another structure
                      (key, {q: {n: x for n, x in m.items() if n != "omega"}  # short of a map
                             for q, m in maps.items()})):
        mesh_module.write_kept(kept, key_, bad)
        assert np.array_equal(_mesh_part(pc, db), solved) and len(solves) == 2
        assert kept.read_bytes() == good
        solves.clear()
    # another scenario's mesh run on this database (a test's swap): another key
    other = tmp_path / "other.toml"
    other.write_text(_meshed(pc.read_text(), 3))
    assert _key(other, db) != key


def _key(scenario: Path, db: Path) -> str:
    d = open_database(db)
    return mesh_module.cache_key(d, refined_scenario(load_scenario(scenario))[0],
                                 d.modes + max(2, d.modes // 2))
