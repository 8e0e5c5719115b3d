"""A Nastran deck in the viewer, in headless Chromium.

Specification: on the mode-shape page of the shipped boom deck (scenarios/nastran_boom_unfold:
12 CBARs, an RBE2 to a sensor plate, in inch), the deck's grid points are drawn as balls and
its elements as tubes between them. With the mode's sine at 0 the balls sit at the deck's
GRID coordinates (read here from the card text, 8-character fields, inch to m) placed by the
elbow's closed form (90 deg about z at the end of the 1.5 m arm); at a quarter period they
are displaced by the drawing scale times the mode's nodal translation (``system_modes``); the
tubes are the deck's CBARs (GA, GB) and the RBE2's links, each ending on its two balls.
Skipped without Chromium, with the reason.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from maneuver.scenario import load_scenario
from maneuver.viewer.browser import READY_JS, Browser, find_chromium, show_time
from maneuver.viewer.frames import draw_scale, frames_from_modes, max_elastic
from maneuver.viewer.scene import write_html
from modal_db import assemble, build_structure, system_modes

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios/nastran_boom_unfold.toml"
DECK = ROOT / "scenarios/nastran/boom.bdf"
CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium on this machine "
                                "(apt-get install chromium)")
INCH = 0.0254  # m

#: JavaScript: the boom's balls (n<i>: centre) and tubes (e<k>: the unit cylinder's two end
#: centres) in the frame of the structure's group (the base frame).
DECK_JS = """JSON.stringify((() => { const out = {}; let st = null;
viewer.scene.traverse(o => { if (o.name === 'structure' && o.parent
                                && o.parent.name === 'flexslew') st = o; });
st.updateMatrixWorld(true);
const inv = st.matrixWorld.clone().invert();
st.traverse(o => { const e = o.parent, b = e && e.parent;
  if (o.isMesh && b && b.name === 'boom' && /^[ne][0-9]+$/.test(e.name)) {
    const M = inv.clone().multiply(o.matrixWorld);
    const ends = e.name[0] === 'n' ? [[0, 0, 0]] : [[0, -0.5, 0], [0, 0.5, 0]];
    out[e.name] = ends.map(p => { const x = new o.position.constructor(...p);
                                  x.applyMatrix4(M); return [x.x, x.y, x.z]; });
  }}); return out; })())"""


def deck_cards(path: Path) -> tuple[dict[int, np.ndarray], list[tuple[int, int]]]:
    """GRID id -> position (inch) and the element grid pairs (CBAR GA GB; RBE2 GN to each
    GM) of a small-field deck, read from the card text's 8-character fields."""
    grids, pairs = {}, []
    for line in path.read_text().splitlines():
        f = [line[i:i + 8].strip() for i in range(0, 72, 8)]
        if f[0] == "GRID":
            grids[int(f[1])] = np.array([float(v) for v in f[3:6]])
        elif f[0] == "CBAR":
            pairs.append((int(f[3]), int(f[4])))
        elif f[0] == "RBE2":
            pairs += [(int(f[2]), int(g)) for g in f[4:] if g]
    return grids, pairs


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """The first mode's page (a 2 s display period) and what the browser shows at its
    quarter and half period."""
    st = build_structure(load_scenario(SCENARIO))
    q = st.scenario.q0
    asm = assemble(st, q)
    ms = system_modes(asm, 2)
    fr = frames_from_modes(st, q, ms, 0, asm=asm, period_s=2.0)
    path = tmp_path_factory.mktemp("decks") / "boom.html"
    write_html(path, fr)
    shown = {}
    with Browser(CHROMIUM) as b:
        b.open(path.resolve().as_uri())
        b.wait_for(READY_JS)
        for t in (0.5, 1.0):  # sin = 1 and sin = 0
            show_time(b, t)
            shown[t] = {k: np.array(v) for k, v in json.loads(b.evaluate(DECK_JS)).items()}
    phi = np.asarray(asm.T @ ms.shapes[:, 0]).reshape(-1, 6)[:, :3]
    return st, fr, phi, shown


def _rigid_grids(st) -> np.ndarray:
    """The deck's grids (the mesh's node order) where the elbow's 90 deg puts them, m."""
    grids, _ = deck_cards(DECK)
    x = np.array([grids[g] for g in st.meshes["boom"].node_ids]) * INCH
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return np.array([1.5, 0.0, 0.0]) + x @ Rz.T


def test_deck_grids_are_drawn_where_the_deck_puts_them(page):
    """Sine 0: every ball at its GRID placed by the elbow. Achieved 9.7e-8 m; bound 4.8e-7 m:
    float32 node positions (stored, then drawn) of coordinates up to 4.6 m, 2.4e-7 m each."""
    st, fr, _, shown = page
    want = _rigid_grids(st)
    got = np.array([shown[1.0][f"n{i}"][0] for i in range(len(want))])
    err = float(np.abs(got - want).max())
    print(f"\n[decks] {len(want)} grid balls at sine 0 within {err:.1e} m of the deck's GRIDs")
    assert len([k for k in shown[1.0] if k[0] == "n"]) == 15  # 13 tube grids, 2 plate grids
    assert err <= 4.8e-7


def test_deck_grids_move_with_the_mode_and_the_tubes_follow(page):
    """Quarter period: each ball displaced by the drawing scale times the mode's translation
    at its grid (the peak drawn is 7.5 % of the structure's size, so centimetres); each tube
    joins the balls of its CBAR's GA, GB or of the RBE2's grids (measured 1.2e-7 m; bound
    4.8e-7 m: the tube's float32 midpoint, quaternion and length against the balls')."""
    st, fr, phi, shown = page
    ids = list(st.meshes["boom"].node_ids)
    off = st.node_offset["boom"]
    s = draw_scale(fr)
    # the mode scaled to its shown peak translation (max_elastic: the frames' own)
    amp = max_elastic(fr) / float(np.linalg.norm(phi, axis=1).max())
    want = _rigid_grids(st) + s * amp * phi[off:off + len(ids)]
    got = np.array([shown[0.5][f"n{i}"][0] for i in range(len(ids))])
    moved = float(np.linalg.norm(got - _rigid_grids(st), axis=1).max())
    err = float(np.abs(got - want).max())
    print(f"[decks] quarter period: balls moved up to {moved:.3f} m, within {err:.1e} m of "
          f"scale x mode (scale {s:g})")
    assert moved > 0.05  # visibly deformed
    # the stored total positions are float32 (6e-8 of ~4 m, 2.4e-7 m), the drawing scale
    # multiplies their difference from the rigid ones: bound s x 4.8e-7 m (two roundings)
    assert err <= s * 4.8e-7
    _, pairs = deck_cards(DECK)
    tubes = {k: v for k, v in shown[0.5].items() if k[0] == "e"}
    assert len(tubes) == len(pairs) == 14
    ends = {tuple(sorted((ids.index(ga), ids.index(gb)))) for ga, gb in pairs}
    worst = 0.0
    for v in tubes.values():
        i = int(np.argmin(np.linalg.norm(got - v[0], axis=1)))
        j = int(np.argmin(np.linalg.norm(got - v[1], axis=1)))
        assert tuple(sorted((i, j))) in ends
        worst = max(worst, float(np.abs(v - got[[i, j]]).max()))
    print(f"[decks] {len(tubes)} tubes end on their grids' balls within {worst:.1e} m")
    assert worst <= 4.8e-7, worst
