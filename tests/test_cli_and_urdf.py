"""The command line's output, the URDF route and the shipped scenarios."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import SCENARIOS

from modal_db.assembly import assemble
from modal_db.cli import main
from modal_db.kinematics import frame_position, place
from modal_db.modes import system_modes
from modal_db.scenario import load_scenario
from modal_db.structure import build_structure

CASE2 = SCENARIOS / "paper" / "l_beam_case2.toml"
ARM = SCENARIOS / "urdf_flexible_arm.toml"


def test_modes_json_equals_the_api(capsys):
    assert main(["modes", str(CASE2), "--json", "--count", "8", "--at", "elbow=45"]) == 0
    out = json.loads(capsys.readouterr().out)
    s = load_scenario(CASE2)
    st = build_structure(s)
    ms = system_modes(assemble(st, np.radians([45.0])), 8)
    # Plumbing (the CLI prints what the API computes); the values are verified elsewhere.
    assert np.allclose(out["frequencies_hz"], ms.frequencies_hz, rtol=1e-12)
    assert out["at_deg"] == {"elbow": 45.0}
    assert all(m["reference_hz"] is None for m in out["modes"])  # reference is for 90 deg
    assert len(out["effective_mass"]["per_mode"]) == 8


def test_modes_table_shows_reference_and_deviation(capsys):
    assert main(["modes", str(CASE2)]) == 0
    text = capsys.readouterr().out
    assert "ref [Hz]" in text and "paper, Table 2, case 2" in text
    first = text.splitlines()[2].split()
    # Plumbing of the table; the number itself against the paper's two digits.
    assert first[0] == "1" and first[2] == "B2" and first[-2] == "0.67"
    assert abs(float(first[1]) - 0.67) <= 0.005
    assert main(["modes", str(CASE2), "--component", "B1"]) == 0
    text = capsys.readouterr().out
    assert "clamped-outboard-inertia" in text and "B1         axial" in text


def test_reference_command_side_by_side(capsys):
    cases = [str(SCENARIOS / "paper" / f"l_beam_case{c}.toml") for c in (1, 2, 3)]
    assert main(["reference", *cases]) == 0
    text = capsys.readouterr().out
    assert "== system modes" in text and "== component modes of B2 (clamped)" in text
    assert "42 distinct reference entries" in text


def test_urdf_tree_geometry_matches_pinocchio_urdf_model():
    s = load_scenario(ARM)
    st = build_structure(s)
    assert [j.name for j in s.movable] == ["shoulder", "elbow"]
    q = np.radians([30.0, 60.0])
    assert np.allclose(s.q0, q)
    # Independent: Pinocchio's own model of the URDF places the payload frame.
    model = pin.buildModelFromUrdf(str(SCENARIOS / "urdf" / "flexible_arm.urdf"))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    payload = data.oMf[model.getFrameId("payload")].translation
    pl = place(st.tree, q)
    assert np.allclose(pl.origin["payload"], payload, atol=1e-12)
    # By hand: link1 from (0, 0, 0.1) at 30 deg, link2 at 90 deg.
    c, sn = np.cos(np.radians(30)), np.sin(np.radians(30))
    assert np.allclose(pl.nodes["link1"][-1], [c, sn, 0.1], atol=1e-12)
    assert np.allclose(frame_position(st.tree, q, st.tree.point_frames["tip"]),
                       [c, sn + 0.8, 0.1], atol=1e-12)


def test_urdf_masses_come_from_the_urdf_and_the_beams():
    s = load_scenario(ARM)
    st = build_structure(s)
    masses = {b: m.mass() for b, m in st.meshes.items()}
    assert masses["base_link"] == pytest.approx(20.0) and masses["payload"] == pytest.approx(2.0)
    assert masses["link1"] == pytest.approx(2700.0 * 5.372e-4 * 1.0, rel=1e-12)
    # The Pinocchio model carries the same total mass (its inertias are what rnea will use).
    assert sum(i.mass for i in st.tree.model.inertias) == pytest.approx(sum(masses.values()))


def test_urdf_errors_are_one_line(write_toml, tmp_path, capsys):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    p = write_toml(f'[tree]\nurdf = "{bad.name}"\n')
    assert main(["modes", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "tree.urdf" in err and str(p) in err
    cont = tmp_path / "cont.urdf"
    cont.write_text("<robot name='x'><link name='a'/><link name='b'/>"
                    "<joint name='j' type='continuous'><parent link='a'/><child link='b'/>"
                    "<axis xyz='0 0 1'/></joint></robot>")
    p = write_toml(f'[tree]\nurdf = "{cont.name}"\n', name="c.toml")
    assert main(["modes", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a revolute or fixed joint" in err and "not supported" in err


def test_lattice_boom_default_size_is_large():
    s = load_scenario(SCENARIOS / "lattice_boom.toml")
    asm = assemble(build_structure(s), s.q0)
    assert asm.n >= 20_000


@pytest.mark.parametrize("path", sorted(SCENARIOS.rglob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_scenario_runs(path, capsys):
    if path.name == "lattice_boom.toml":
        args = ["--count", "4"]
    else:
        args = []
    assert main(["modes", str(path), *args]) == 0
    assert "system modes" in capsys.readouterr().out
