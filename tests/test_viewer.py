"""The viewer's data and drawing (issue 6), without a server or a browser.

Specification: frames are decimated to the user's frame rate; a mode-shape animation is the
mode's nodal translations times a sine; the automatic scale draws the largest elastic
displacement as 7.5 % of the structure's size; frames survive an HDF5 round trip; a frame is
sent as transforms and positions (its cost per frame is fixed by the element and node counts,
not by any mesh); the default demo's size of animation stays far below 20 MB; and the page
states the scale.
"""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import synthetic_frames
from scipy.spatial.transform import Rotation

from maneuver.scenario import load_scenario
from maneuver.viewer.frames import (
    TARGET_FRACTION,
    auto_scale,
    decimate,
    frames_from_modes,
    max_elastic,
    read_frames,
    structure_size,
    write_frames,
)
from maneuver.viewer.scene import drawn_nodes, static_html, tracks, write_html
from modal_db import assemble, build_structure, system_modes
from modal_db.errors import ModalDbError
from modal_db.kinematics import place

ROOT = Path(__file__).resolve().parents[1]
L_BEAM = ROOT / "scenarios/paper/l_beam_case2.toml"
ARM = ROOT / "scenarios/two_link_arm.toml"


@pytest.fixture(scope="module")
def l_beam():
    st = build_structure(load_scenario(L_BEAM))
    q = st.scenario.q0
    asm = assemble(st, q)
    return st, q, asm, system_modes(asm, 3)


def test_decimate_to_the_frame_rate():
    t = np.arange(0.0, 120.0 + 1e-9, 1e-3)  # 120 s sampled at 1 kHz
    k = decimate(t, 30.0)
    assert k[0] == 0 and k[-1] == t.size - 1
    assert k.size == 3601  # one frame per 1/30 s tick from 0 to 120 s inclusive
    # each kept time is the sample nearest its tick: within half a sample step (0.5 ms),
    # plus float rounding of the tick grid
    assert np.max(np.abs(t[k] - np.arange(3601) / 30.0)) <= 0.5e-3 + 1e-9
    assert decimate(t, 10.0).size == 1201
    sparse = np.array([0.0, 1.0, 2.5])  # sparser than the grid: all kept
    assert decimate(sparse, 30.0).tolist() == [0, 1, 2]
    with pytest.raises(ValueError):
        decimate(t, 0.0)


def test_mode_shape_frames_are_the_mode_times_a_sine(l_beam):
    st, q, asm, ms = l_beam
    fr = frames_from_modes(st, q, ms, 0, amplitude=0.3, period_s=2.0, fps=30, asm=asm)
    assert fr.count == 121 and fr.t[-1] == pytest.approx(4.0)
    pl = place(st.tree, q)
    phi = (asm.T @ ms.shapes[:, 0]).reshape(-1, 6)[:, :3]
    phi = 0.3 * phi / np.linalg.norm(phi, axis=1).max()
    for name, b in fr.bodies.items():
        off, n = st.node_offset[name], st.meshes[name].n_nodes
        # float32 storage of ~10 m coordinates: 1e-6 relative, i.e. 1e-5 m
        np.testing.assert_allclose(b.rigid_nodes[7], pl.nodes[name], atol=1e-5)
        np.testing.assert_allclose(b.nodes[0], pl.nodes[name], atol=1e-5)  # sin 0 = 0
        # frame 15 is t = 0.5 s, a quarter period: sin = 1
        np.testing.assert_allclose(b.nodes[15] - b.rigid_nodes[15], phi[off:off + n],
                                   atol=1e-5)
    assert max_elastic(fr) == pytest.approx(0.3, rel=1e-5)
    assert f"{ms.frequencies_hz[0]:.4f} Hz" in fr.title  # the title names the mode drawn


def test_automatic_scale_makes_the_deflection_visible(l_beam):
    st, q, asm, ms = l_beam
    fr = frames_from_modes(st, q, ms, 1, amplitude=1e-3, asm=asm)
    s = auto_scale(fr)
    drawn = s * max_elastic(fr) / structure_size(fr)
    # rounding to two significant digits moves the scale by at most 5 %
    assert drawn == pytest.approx(TARGET_FRACTION, rel=0.05)
    # the drawn nodes are the rigid ones plus s times the elastic displacement
    b = fr.bodies["B2"]
    np.testing.assert_allclose(drawn_nodes(b, s) - b.rigid_nodes,
                               s * (b.nodes.astype(float) - b.rigid_nodes), atol=1e-4)


def test_element_tubes_join_their_drawn_nodes(l_beam):
    st, q, asm, ms = l_beam
    fr = frames_from_modes(st, q, ms, 0, asm=asm)
    s = 10.0
    by_path = {tr.path: tr for tr in tracks(fr, s)}
    for name, b in fr.bodies.items():
        x = drawn_nodes(b, s)
        for k, (i, j) in enumerate(b.elements):
            tr = by_path[f"/meshcat/flexslew/structure/{name}/e{k}"]
            f = 20
            R = Rotation.from_quat(tr.quaternion[f]).as_matrix()
            ends = [tr.position[f] + R @ (tr.scale[f] * [0.0, h, 0.0]) for h in (-0.5, 0.5)]
            # the unit cylinder's end centres land on the nodes (float64 arithmetic on
            # float32 node data: 1e-9 m)
            np.testing.assert_allclose(ends, [x[f, i], x[f, j]], atol=1e-9)


def test_frames_round_trip_through_hdf5(tmp_path):
    st = build_structure(load_scenario(ARM))  # two beams and a rigid payload
    q = np.radians([10.0, 60.0])
    asm = assemble(st, q)
    fr = frames_from_modes(st, q, system_modes(asm, 2), 1, asm=asm, scale=4.0)
    with h5py.File(tmp_path / "r.h5", "w") as f:
        write_frames(f.create_group("viewer"), fr)
    with h5py.File(tmp_path / "r.h5", "r") as f:
        back = read_frames(f["viewer"])
    assert back.title == fr.title and back.scale == 4.0
    assert list(back.bodies) == ["link1", "link2", "payload"]  # scenario order, not h5 order
    for name, b in fr.bodies.items():
        c = back.bodies[name]
        assert (c.kind, c.color, c.radius, dict(c.shape)) == (b.kind, b.color, b.radius,
                                                               dict(b.shape))
        for key in ("elements", "nodes", "rigid_nodes", "rotation", "origin",
                    "elastic_rotation"):
            np.testing.assert_array_equal(getattr(c, key), getattr(b, key))  # lossless
    np.testing.assert_array_equal(back.t, fr.t)
    auto = fr.with_scale(None)
    with h5py.File(tmp_path / "a.h5", "w") as f:
        write_frames(f.create_group("v"), auto)
        assert read_frames(f["v"]).scale is None
        f.create_group("other")
        with pytest.raises(ModalDbError, match="not viewer frames"):
            read_frames(f["other"])


def _html_bytes(frames) -> int:
    return len(static_html(frames).encode("utf-8"))


def test_a_frame_costs_transforms_not_meshes():
    """Per-frame cost of 2 beams x 9 nodes: 16 elements x (position 3 + quaternion 4 + scale
    3 values + 3 key times) + 18 nodes x (3 + 1) + 2 ghost poses x (3 + 4 + 2) float32, in
    base64 (4/3). A mesh per frame (a 50-segment tube has hundreds of vertices per element)
    would be tens of times more."""
    a, b = synthetic_frames(n_frames=600), synthetic_frames(n_frames=1200)
    per_frame = (_html_bytes(b) - _html_bytes(a)) / 600
    expected = (16 * 13 + 18 * 4 + 2 * 9) * 4 * 4 / 3
    # the difference of two pages removes the fixed part; base64 padding and msgpack
    # headers are per track, not per frame: 1 % covers the rest
    assert expected * 0.99 <= per_frame <= expected * 1.01


def test_default_demo_sized_animation_is_far_below_20_mb(tmp_path, capsys):
    """2 beams x 9 nodes (the L-beam unfold's mesh), 120 s at 30 fps = 3600 frames."""
    fr = synthetic_frames(n_bodies=2, n_nodes=9, n_frames=3600)
    size = write_html(tmp_path / "demo.html", fr)
    with capsys.disabled():
        print(f"\n[viewer] 2 beams x 9 nodes x 3600 frames: offline HTML {size / 1e6:.2f} MB")
    assert size <= 20e6


def test_page_states_the_scale_and_is_self_contained(l_beam):
    st, q, asm, ms = l_beam
    fr = frames_from_modes(st, q, ms, 0, asm=asm)
    page = static_html(fr)
    assert f"deformation x {auto_scale(fr):g} (automatic)" in page
    assert "deformation x 3 (set)" in static_html(fr.with_scale(3.0))
    # three.js is inlined: no script, link or image is loaded from elsewhere (the browser
    # test checks what the page actually requests)
    assert "MeshCat.Viewer" in page and len(page) > 800_000
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", page)


def test_view_command_replays_a_results_file(tmp_path, capsys):
    from maneuver.cli import main

    fr = synthetic_frames(n_frames=300, fps=60.0)  # 5 s stored at 60 fps
    with h5py.File(tmp_path / "run.h5", "w") as f:
        write_frames(f.create_group("viewer"), fr)
    out = tmp_path / "run.html"
    assert main(["view", str(tmp_path / "run.h5"), "--html", str(out), "--scale", "2",
                 "--fps", "30"]) == 0
    text = capsys.readouterr().out
    assert f"html:    {out}" in text and "151 frames" in text  # decimated 60 -> 30 fps
    assert "deformation x 2 (set)" in text and "deformation x 2 (set)" in out.read_text()
    assert main(["view", str(tmp_path / "run.h5"), "--group", "/nothing"]) == 2
    assert "no group /nothing" in capsys.readouterr().err


def test_modeshape_command_writes_a_page(tmp_path, capsys):
    from maneuver.cli import main

    out = tmp_path / "m.html"
    assert main(["modeshape", str(ARM), "--at", "elbow=45", "--mode", "2", "--html",
                 str(out)]) == 0
    text = capsys.readouterr().out
    assert "mode 2" in text and "elbow=45 deg" in text and "deformation x" in text
    assert out.stat().st_size > 800_000
    assert main(["modeshape", str(ARM), "--mode", "99", "--html", str(out)]) == 2
    assert "--mode: expected a mode number from 1 to 48" in capsys.readouterr().err
