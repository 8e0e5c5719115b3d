"""Nastran decks in the Exudyn engine (``--method exudyn``).

Specification: a deck of prismatic CBARs with PARAM,COUPMASS,1 and a CONM2 is built as the
engine's geometrically exact beams and a rigid inertia, so that its slew in Exudyn is the
slew of the TOML model of the same structure (beams of the same section and mesh, a point
mass) in Exudyn, to round-off; ours agrees with Exudyn on it as on the TOML model. A deck with
what those beams do not hold (lumped mass, rigid elements, springs, rods, offsets, tapers,
nonstructural mass, ...) is refused in one line naming the body and what it has, exit 2,
nothing written.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import nastran_card as card
from helpers import write_deck
from test_nastran import B2_BEAM, B2_DECK, IY, IZ, PAYLOAD, TOML_HEAD, A, J, chain_cards

from maneuver.cli import main as maneuver

pytest.importorskip("pyNastran")

E, NU, RHO = 7.0e10, 0.3, 2700.0
#: The elbow's short slew and the database it reads (two grid points a move).
SLEW = """
[points.tip]
body = "B2"
at = [1.5, 0.0, 0.0]

[database]
modes = 6
guard = 2

[database.joints.elbow]
from_deg = 30.0
to_deg = 50.0
step_deg = 10.0

[slew]
duration = 0.5

[[slew.joints.elbow]]
type = "move"
to_deg = 50.0
duration = 0.4
profile = "polynomial-345"
"""
#: The payload of test_nastran's PAYLOAD as a CONM2 on GRID 6 (the deck's tip).
CONM2 = card("CONM2", 90, 6, None, 3.0, 0.0, 0.1, 0.05, None, 0.02, -0.001, 0.03, -0.002,
             -0.003, 0.04)
#: In a planar structure: in the plane, principal axes.
PLANAR_CONM2 = card("CONM2", 90, 6, None, 3.0, 0.0, 0.1, 0.0, None, 0.02, 0.0, 0.03, 0.0,
                    0.0, 0.04)
PLANAR_PAYLOAD = """
[point_masses.payload]
body = "B2"
at = [1.5, 0.1, 0.0]
mass = 3.0
inertia = [0.02, 0.03, 0.04]
"""
PLANAR_HEAD = TOML_HEAD.replace('[base]\ntype = "clamped"\n',
                                '[base]\ntype = "clamped"\nplanar = true\n')


def deck(path: Path, coupled: bool = True, elements=None, extra=(), pbar=None,
         conm2: str = CONM2) -> None:
    """The 1.5 m B2 of five CBARs (test_nastran's bar_deck), optionally lumped, its
    elements' cards replaced, more cards, another PBAR."""
    cards = ([card("PARAM", "COUPMASS", 1)] if coupled else [])
    chain = chain_cards(1, 0.0, 1.5, 5)
    cards += chain[:6] + (chain[6:] if elements is None else list(elements))
    cards += [pbar or card("PBAR", 1, 1, A, IZ, IY, J), card("MAT1", 1, E, None, NU, RHO)]
    write_deck(path, cards + [conm2] + list(extra))


@pytest.fixture(scope="module", params=["3D", "planar"])
def runs(request, tmp_path_factory):
    """Our slew and Exudyn's of the TOML model and of the deck, 3D and planar."""
    from maneuver.run import run_slew
    from maneuver.scenario import load_scenario
    from modal_db.build import build_database

    planar = request.param == "planar"
    head, payload = (PLANAR_HEAD, PLANAR_PAYLOAD) if planar else (TOML_HEAD, PAYLOAD)
    assert head.count("planar = true") == int(planar)
    tmp = tmp_path_factory.mktemp("exudyn_decks")
    deck(tmp / "b2.bdf", conm2=PLANAR_CONM2 if planar else CONM2)
    (tmp / "toml.toml").write_text(head + B2_BEAM + payload + SLEW)
    (tmp / "deck.toml").write_text(head + B2_DECK + SLEW)
    out = {}
    for name in ("toml", "deck"):
        build_database(tmp / f"{name}.toml", tmp / f"{name}.h5", progress=False)
        scen = load_scenario(tmp / f"{name}.toml")
        for method in ("exudyn", "system-modes"):
            out[name, method] = run_slew(scen, method, str(tmp / f"{name}.h5"), fps=None)
    out["planar"] = planar
    return out


def test_a_beam_deck_is_the_engines_beams(runs):
    """The deck's Exudyn slew against the TOML model's: the same beams and inertia, to
    round-off of the solve. The two meshes' nodes differ by 1.1e-16 m (the deck's GRID x
    written and read back); in 3D (Newton's relative tolerance 1e-6) that stays 1.9e-13 of
    the 0.28 m peak tip deflection, bound 1e-11; planar (tolerance 1e-4, where Newton stops
    moves with such round-off) 3.4e-6, bound 1e-5. Ours against Exudyn on the deck, the same
    figure as on the TOML model (1.2 % / 1.5 %: 6 modes against the engine's geometrically
    exact beams at a deflection of a fifth of the beam): within 1e-8 of it in 3D (measured
    4.9e-11, our two databases' round-off), 1e-5 planar (measured 6.5e-7, the planar
    engine's own 3.4e-6 between the two)."""
    from maneuver.results import elastic_difference

    ex = elastic_difference(runs["deck", "exudyn"], runs["toml", "exudyn"], "tip")
    ours_deck = elastic_difference(runs["deck", "system-modes"], runs["deck", "exudyn"], "tip")
    ours_toml = elastic_difference(runs["toml", "system-modes"], runs["toml", "exudyn"], "tip")
    peak = float(np.linalg.norm(runs["deck", "exudyn"].elastic["tip"], axis=1).max())
    print(f"\n[exudyn decks] deck vs TOML in Exudyn {ex:.1e}; ours vs Exudyn {ours_deck:.4f} "
          f"(deck), {ours_toml:.4f} (TOML), {abs(ours_deck - ours_toml):.1e} apart; "
          f"peak {peak:.3f} m")
    assert peak > 0.01
    assert ex <= (1e-5 if runs["planar"] else 1e-11), ex
    assert abs(ours_deck - ours_toml) <= (1e-5 if runs["planar"] else 1e-8)


#: Deck variants the engine does not build: (name, deck() arguments, what the line names).
REFUSED = [
    ("lumped", dict(coupled=False), "lumped mass"),
    ("rbe2", dict(extra=[card("GRID", 50, None, 1.5, 0.1, 0.0),
                         card("RBE2", 60, 6, 123456, 50)]), "rigid elements (RBE2)"),
    ("offset", dict(elements=[card("CBAR", 1 + i, 1, 1 + i, 2 + i, 0.0, 1.0, 0.0, None, None,
                                   None, 0.0, 0.0, 0.01 if i == 4 else 0.0)
                              for i in range(5)]), "bar offsets (WA, WB)"),
    ("rod", dict(extra=[card("CROD", 9, 2, 1, 6), card("PROD", 2, 1, A, J)]),
     "rods (CROD, CONROD)"),
    ("nsm", dict(pbar=card("PBAR", 1, 1, A, IZ, IY, J, 0.5)), "nonstructural mass"),
    ("spring", dict(extra=[card("GRID", 51, None, 1.5, 0.0, 0.0),
                           card("CELAS2", 70, 1.0e5, 6, 2, 51, 2)]), "springs"),
]


@pytest.mark.parametrize("name,kw,named", REFUSED, ids=[r[0] for r in REFUSED])
def test_what_the_engine_does_not_build_is_one_line(name, kw, named, tmp_path, capsys):
    deck(tmp_path / "b2.bdf", **kw)
    (tmp_path / "deck.toml").write_text(TOML_HEAD + B2_DECK + SLEW)
    before = sorted(tmp_path.iterdir())
    status = maneuver(["run", str(tmp_path / "deck.toml"), "--method", "exudyn", "-o",
                       str(tmp_path / "r.h5")])
    err = capsys.readouterr().err.strip()
    assert status == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "deck.toml: bodies.B2.type: expected for --method exudyn a deck of prismatic" in err
    assert f"it has {named}" in err, err
    assert sorted(tmp_path.iterdir()) == before  # nothing written
