"""Nastran decks as bodies (issue 14, item 1), against models that do not read decks:

* the same structure as TOML bodies (the deck with PARAM,COUPMASS,1 has the frame elements'
  consistent mass, so the same elements give the same matrices): CBAR/PBAR, CBEAM/PBEAM,
  PBARL and PBEAML tubes, CONM2 and CONM1 at offsets, an RBE2 spider, an RBE2 + CELAS2 hinge
  (an elastic revolute joint in TOML), grids named by joints and points;
* Nastran's default lumped mass: an axial chain against its closed form, a bending chain
  with a tip mass against a hand-assembled lumped-mass model solved by scipy.linalg.eigh;
* a CROD truss against a hand-assembled truss;
* the same deck in in-lbf-s (with and without PARAM,WTMASS), mm-t-s and explicit factors,
  mixed with SI bodies, against the deck in SI.

The decks are written by each test (``tests/helpers.py``: ``nastran_card``), so that the test
states its structure.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from helpers import nastran_card as card
from helpers import write_deck

from modal_db.assembly import assemble
from modal_db.bodies import rigid_inertia
from modal_db.cli import main as modal_db
from modal_db.loads import point_map
from modal_db.modes import system_modes
from modal_db.scenario import load_scenario
from modal_db.structure import build_structure

pytest.importorskip("pyNastran")

# Aluminium-like tube and rectangle sections, SI.
E, NU, RHO = 7.0e10, 0.3, 2700.0
A, IZ, IY, J = 4e-4, 3.0e-8, 5.0e-8, 6.0e-8


def modes(path: Path, count: int, q=None):
    st = build_structure(load_scenario(path))
    asm = assemble(st, st.scenario.q0 if q is None else np.radians(q))
    return st, asm, system_modes(asm, count)


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.abs(b)))


def chain_cards(first: int, x0: float, x1: float, n: int, elem: str = "CBAR", pid: int = 1,
                first_eid: int = 1, v=(0.0, 1.0, 0.0)) -> list[str]:
    """GRIDs first..first+n along x from x0 to x1 and n elements between them."""
    out = [card("GRID", first + i, None, x0 + (x1 - x0) * i / n, 0.0, 0.0) for i in range(n + 1)]
    out += [card(elem, first_eid + i, pid, first + i, first + i + 1, *v) for i in range(n)]
    return out


TOML_HEAD = f"""
[base]
type = "clamped"

[analysis]
modes = 10

[bodies.B1]
type = "beam"
length = 2.0
elements = 6
area = {A}
iy = {IY}
iz = {IZ}
torsion_constant = {J}
youngs_modulus = {E}
poisson_ratio = {NU}
density = {RHO}

[joints.root]
type = "fixed"
parent = "base"
child = "B1"

[joints.elbow]
type = "revolute"
parent = "B1"
child = "B2"
at = [2.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
angle_deg = 30.0
"""

B2_BEAM = f"""
[bodies.B2]
type = "beam"
length = 1.5
elements = 5
area = {A}
iy = {IY}
iz = {IZ}
torsion_constant = {J}
youngs_modulus = {E}
poisson_ratio = {NU}
density = {RHO}
"""

B2_DECK = """
[bodies.B2]
type = "nastran"
file = "b2.bdf"
units = "SI"
root_grid = 1
"""

WRIST_TOML = """
[bodies.B3]
type = "rigid"
mass = 2.0
center_of_mass = [0.1, 0.0, 0.0]
inertia = [0.01, 0.02, 0.03]

[joints.wrist]
type = "revolute"
parent = "B2"
child = "B3"
{at}
axis = [0.0, 1.0, 0.0]
angle_deg = 20.0

[points.tip]
body = "B2"
{at}
"""

PAYLOAD = """
[point_masses.payload]
body = "B2"
at = [1.5, 0.1, 0.05]
mass = 3.0
inertia = [0.02, 0.03, 0.04, 0.001, 0.002, 0.003]
"""


def bar_deck(path: Path, coupled: bool = True, extra=()) -> None:
    cards = ([card("PARAM", "COUPMASS", 1)] if coupled else []) + chain_cards(1, 0.0, 1.5, 5)
    cards += [card("PBAR", 1, 1, A, IZ, IY, J), card("MAT1", 1, E, None, NU, RHO)]
    write_deck(path, cards + list(extra))


def compare(tmp_path: Path, toml_text: str, deck_text: str, count: int = 10,
            angles=((30.0, 20.0), (90.0, -45.0)), shapes: bool = True) -> float:
    """Largest relative frequency difference (and, with ``shapes``, the largest difference of
    the sign-aligned, mass-normalised shapes relative to their largest entry) between the
    TOML model and the deck model, at several configurations."""
    a, b = tmp_path / "toml.toml", tmp_path / "deck.toml"
    a.write_text(toml_text)
    b.write_text(deck_text)
    worst = 0.0
    for q in angles:
        _, _, ma = modes(a, count, q)
        _, _, mb = modes(b, count, q)
        worst = max(worst, rel(mb.frequencies_hz, ma.frequencies_hz))
        if shapes:
            Va, Vb = ma.shapes, mb.shapes
            assert Va.shape == Vb.shape
            s = np.sign(np.sum(Va * Vb, axis=0))
            worst = max(worst, float(np.abs(Vb * s - Va).max() / np.abs(Va).max()))
    return worst


def test_cbar_deck_equals_toml_beams(tmp_path):
    """CBAR/PBAR with PARAM,COUPMASS,1 and the TOML beam of the same section and mesh: the
    same matrices (to 4e-16 of their largest entry), so the same modes, with an offset
    payload (CONM2 against a TOML point mass) and a child joint at a named grid. Bound 1e-9
    (the issue asks 1e-6): the lowest eigenvalues are 1e-11 of the stiffness' norm, which
    turns the matrices' round-off into 1e-10 of a frequency or a shape."""
    bar_deck(tmp_path / "b2.bdf", extra=[
        card("CONM2", 90, 6, None, 3.0, 0.0, 0.1, 0.05, None, 0.02, -0.001, 0.03, -0.002,
             -0.003, 0.04)])
    toml = TOML_HEAD + B2_BEAM + WRIST_TOML.format(at="at = [1.5, 0.0, 0.0]") + PAYLOAD
    deck = TOML_HEAD + B2_DECK + WRIST_TOML.format(at="grid = 6")
    d = compare(tmp_path, toml, deck)
    print(f"CBAR deck against TOML beams: {d:.2e}")
    assert d < 1e-9


def test_cbeam_pbeam_deck_equals_toml_tube(tmp_path):
    """A tube of CBEAM/PBEAM (K1 = K2 = 0: no shear flexibility) and CBAR/PBAR (K1, K2
    blank: none either) segments against the TOML tube (A = pi (ro^2 - ri^2), I = pi (ro^4 -
    ri^4) / 4, J = 2 I); CONM1 of a rigid body's form against a point mass. (The PBARL and
    PBEAML tubes have Nastran's shear factor: test_library_sections_equal_their_pbar.)"""
    ro, ri = 0.02, 0.016
    At, It = math.pi * (ro**2 - ri**2), math.pi * (ro**4 - ri**4) / 4.0
    cards = [card("PARAM", "COUPMASS", 1)]
    cards += [card("GRID", 1 + i, None, 0.3 * i, 0.0, 0.0) for i in range(6)]
    cards += [card("CBEAM", 1, 1, 1, 2, 0.0, 1.0, 0.0), card("CBEAM", 2, 1, 2, 3, 0.0, 1.0, 0.0),
              card("CBEAM", 3, 2, 3, 4, 0.0, 1.0, 0.0), card("CBAR", 4, 3, 4, 5, 0.0, 1.0, 0.0),
              card("CBAR", 5, 3, 5, 6, 0.0, 1.0, 0.0)]
    # PBEAM: station A, a blank line of stress points, then K1 = K2 = 0 (no shear
    # flexibility; the default 1.0 would make it a Timoshenko beam).
    cards += [card("PBEAM", 1, 1, At, It, It, 0.0, 2 * It, 0.0, *([None] * 8), 0.0, 0.0),
              card("PBEAM", 2, 1, At, It, It, 0.0, 2 * It, 0.0, *([None] * 8), 0.0, 0.0),
              card("PBAR", 3, 1, At, It, It, 2 * It),
              card("MAT1", 1, E, None, NU, RHO)]
    # CONM1 at GRID 3: m = 1.5 at c = (0, 0.05, 0) from the grid, I_c = diag(0.01, 0.02, 0.03):
    # M21 = m [c]x, M22 = I_c - m [c]x [c]x (lower triangle, Nastran's CONM1 order).
    m, c = 1.5, np.array([0.0, 0.05, 0.0])
    S = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    M6 = np.zeros((6, 6))
    M6[:3, :3] = m * np.eye(3)
    M6[3:, :3] = m * S
    M6[:3, 3:] = -m * S
    M6[3:, 3:] = np.diag([0.01, 0.02, 0.03]) - m * S @ S
    lower = [M6[i, j] for i in range(6) for j in range(i + 1)]
    cards.append(card("CONM1", 91, 3, None, *lower))
    write_deck(tmp_path / "b2.bdf", cards)
    tube = B2_BEAM.replace(f"area = {A}", f"area = {At}").replace(
        f"iy = {IY}", f"iy = {It}").replace(f"iz = {IZ}", f"iz = {It}").replace(
        f"torsion_constant = {J}", f"torsion_constant = {2 * It}")
    pm = ('\n[point_masses.conm1]\nbody = "B2"\nat = [0.6, 0.05, 0.0]\nmass = 1.5\n'
          'inertia = [0.01, 0.02, 0.03]\n')
    toml = TOML_HEAD + tube + WRIST_TOML.format(at="at = [1.5, 0.0, 0.0]") + pm
    deck = TOML_HEAD + B2_DECK + WRIST_TOML.format(at="grid = 6")
    d = compare(tmp_path, toml, deck)
    print(f"CBEAM/PBEAM/PBAR deck against the TOML tube: {d:.2e}")
    assert d < 1e-9


def test_rbe2_spider_and_offset_mass_equal_a_point_mass(tmp_path):
    """An RBE2 (CM 123456) from the tip grid to a grid 0.2 m off the axis carrying a CONM2
    offset a further 0.05 m: a rigid payload at [1.5, 0.2, 0.05], as the TOML point mass
    there (its node the tip, the lever the link). The dependent grid is not a node of the
    TOML model, so shapes are compared at the reduced DOFs, which coincide."""
    bar_deck(tmp_path / "b2.bdf", extra=[
        card("GRID", 7, None, 1.5, 0.2, 0.0), card("RBE2", 80, 6, 123456, 7),
        card("CONM2", 90, 7, None, 3.0, 0.0, 0.0, 0.05, None, 0.02, -0.001, 0.03, -0.002,
             -0.003, 0.04)])
    pm = PAYLOAD.replace("at = [1.5, 0.1, 0.05]", "at = [1.5, 0.2, 0.05]")
    toml = TOML_HEAD + B2_BEAM + WRIST_TOML.format(at="at = [1.5, 0.0, 0.0]") + pm
    deck = TOML_HEAD + B2_DECK + WRIST_TOML.format(at="grid = 6")
    d = compare(tmp_path, toml, deck)
    print(f"RBE2 spider with a CONM2 against a TOML point mass: {d:.2e}")
    assert d < 1e-9


def test_rbe2_celas_hinge_equals_an_elastic_joint(tmp_path):
    """Two bar chains in one deck meeting at coincident grids 4 and 40, an RBE2 (CM 12345)
    and a CELAS2 of k = 40 N m/rad on component 6: the hinge of a TOML elastic revolute
    joint about z (stiffness 40) between two beams. The reduced DOFs are ordered
    differently (the deck's hinge rotation comes after its nodes), so the modes are compared
    by their frequencies and by each mode's displacement of the tip point."""
    k = 40.0
    cards = [card("PARAM", "COUPMASS", 1)] + chain_cards(1, 0.0, 0.75, 3)
    cards += chain_cards(40, 0.75, 1.5, 2, first_eid=10)
    cards += [card("PBAR", 1, 1, A, IZ, IY, J), card("MAT1", 1, E, None, NU, RHO),
              card("RBE2", 80, 4, 12345, 40), card("CELAS2", 81, k, 4, 6, 40, 6)]
    write_deck(tmp_path / "b2.bdf", cards)
    half = lambda name, elements: B2_BEAM.replace("[bodies.B2]", f"[bodies.{name}]").replace(  # noqa: E731
        "length = 1.5", "length = 0.75").replace("elements = 5", f"elements = {elements}")
    hinge = ('\n[joints.hinge]\ntype = "revolute"\nparent = "B2"\nchild = "B2b"\n'
             f'at = [0.75, 0.0, 0.0]\naxis = [0.0, 0.0, 1.0]\nstiffness = {k}\n')
    toml = (TOML_HEAD + half("B2", 3) + half("B2b", 2) + hinge
            + '\n[points.tip]\nbody = "B2b"\nat = [0.75, 0.0, 0.0]\n')
    deck = TOML_HEAD + B2_DECK + '\n[points.tip]\nbody = "B2"\ngrid = 42\n'
    (tmp_path / "toml.toml").write_text(toml)
    (tmp_path / "deck.toml").write_text(deck)
    worst = 0.0
    for q in ((30.0,), (75.0,)):
        sa, asma, ma = modes(tmp_path / "toml.toml", 10, q + (0.0,))  # the hinge straight
        sb, asmb, mb = modes(tmp_path / "deck.toml", 10, q)
        worst = max(worst, rel(mb.frequencies_hz, ma.frequencies_hz))
        ua = point_map(sa, asma, "tip")[:3] @ ma.shapes
        ub = point_map(sb, asmb, "tip")[:3] @ mb.shapes
        s = np.sign(np.sum(ua * ub, axis=0))
        worst = max(worst, float(np.abs(ub * s - ua).max() / np.abs(ua).max()))
    print(f"RBE2 + CELAS2 hinge against a TOML elastic joint: {worst:.2e}")
    assert worst < 1e-9


# ---------------------------------------------------------------------------------------------
# Nastran's lumped mass


def clamped_deck_scenario(path: Path, planar: bool = False, root: int = 1) -> Path:
    s = path / "deck.toml"
    s.write_text(f"""
[base]
type = "clamped"
planar = {str(planar).lower()}

[bodies.B]
type = "nastran"
file = "b.bdf"
units = "SI"
root_grid = {root}

[joints.root]
type = "fixed"
parent = "base"
child = "B"
""")
    return s


def test_lumped_axial_chain_closed_form(tmp_path):
    """Nastran's default lumped mass on a clamped chain of n CBARs (bending and twist made
    stiff, so the lowest modes are axial): n springs EA/h and masses rho A h, half at the tip,
    whose modes are omega_j = 2 sqrt(k/m) sin((2j - 1) pi / (4 n)) (the symmetric modes of
    the fixed-fixed chain of 2n springs). Bound 1e-13: the axial DOFs are apart from the
    condensed rotations, what remains is the eigen-solver's round-off (1.5e-15 seen)."""
    n, h, Ab, I = 10, 0.1, 1e-4, 1e-2
    cards = chain_cards(1, 0.0, n * h, n) + [card("PBAR", 1, 1, Ab, I, I, 2 * I),
                                             card("MAT1", 1, E, None, NU, RHO)]
    write_deck(tmp_path / "b.bdf", cards)
    st, asm, m = modes(clamped_deck_scenario(tmp_path), 3)
    k, mass = E * Ab / h, RHO * Ab * h
    closed = [2 * math.sqrt(k / mass) * math.sin((2 * j - 1) * math.pi / (4 * n))
              for j in (1, 2, 3)]
    d = rel(m.omega, closed)
    print(f"lumped axial chain against its closed form: {d:.2e}")
    assert d < 1e-13
    # The rotations have no mass: they are condensed, translations alone remain.
    assert asm.n == 3 * n


@pytest.mark.parametrize("direction, nsi, coupled", [
    ((1.0, 0.0, 0.0), 0.0, False), ((1.0, 1.0, 1.0), 0.0, False),
    ((1.0, 0.0, 0.0), 3e-3, False), ((1.0, 1.0, 1.0), 3e-3, True)])
def test_cbeam_torsion_chain_closed_form(tmp_path, direction, nsi, coupled):
    """A clamped chain of n CBEAMs twists as n springs k = G J / h with the torsional inertia
    i h per element, i = rho (I1 + I2) + NSI (the PBEAM's nonstructural inertia). Nastran's
    lumped mass puts i h / 2 at each end (a CBAR's nothing): omega_j = 2 sqrt(k / (i h))
    sin((2j - 1) pi / (4 n)), as the axial chain. The coupled mass is i h / 6 [[2, 1], [1,
    2]]: omega_j^2 = 6 k / (i h) (1 - cos t_j) / (2 + cos t_j), t_j = (2j - 1) pi / (2 n) (the
    chain's sine modes, the free end the mirror of a chain of 2 n). J is made small so that
    the three lowest modes are torsion. Along x the lumped bending rotations are massless
    coordinates; along the diagonal every rotation has mass, of rank one, which the
    condensation takes along its principal axes. Bound 5e-12: the twist is apart from the
    bending rotations, round-off remains (1.5e-12 seen, coupled along the diagonal)."""
    n, h, Ab, I, Jt = 8, 0.1, 1e-4, 1e-6, 2e-9
    d = np.asarray(direction) / np.linalg.norm(direction)
    cards = [card("PARAM", "COUPMASS", 1)] if coupled else []
    cards += [card("GRID", 1 + i, None, *(d * h * i)) for i in range(n + 1)]
    cards += [card("CBEAM", 1 + i, 1, 1 + i, 2 + i, 0.0, 0.0, 1.0) for i in range(n)]
    cards += [card("PBEAM", 1, 1, Ab, I, I, 0.0, Jt, 0.0, *([None] * 8), None, None, None,
                   None, nsi), card("MAT1", 1, E, None, NU, RHO)]
    write_deck(tmp_path / "b.bdf", cards)
    st, asm, m = modes(clamped_deck_scenario(tmp_path), 3)
    k, inertia = E / (2 * (1 + NU)) * Jt / h, (RHO * 2 * I + nsi) * h
    if coupled:
        t = [(2 * j - 1) * math.pi / (2 * n) for j in (1, 2, 3)]
        closed = [math.sqrt(6 * k / inertia * (1 - math.cos(x)) / (2 + math.cos(x))) for x in t]
    else:
        closed = [2 * math.sqrt(k / inertia) * math.sin((2 * j - 1) * math.pi / (4 * n))
                  for j in (1, 2, 3)]
    err = rel(m.omega, closed)
    print(f"CBEAM torsion chain along {direction}, NSI {nsi}, coupled {coupled}, against "
          f"its closed form: {err:.2e}")
    assert err < 5e-12
    # Lumped: translations and the twist of every free grid remain, the bending rotations
    # are condensed; coupled: all six.
    assert asm.n == (6 if coupled else 4) * n


def hand_lumped_planar_chain(n: int, h: float, EI: float, EA: float, m_node: float,
                             tip_mass: float, tip_inertia: float, phi: float = 0.0
                             ) -> np.ndarray:
    """Circular frequencies of a clamped planar chain of Euler-Bernoulli (phi = 0) or
    Timoshenko (phi = 12 EI / (k G A h^2)) elements with lumped translational masses, the tip
    carrying a point mass with rotary inertia, assembled here from the textbook element
    (Przemieniecki, Theory of Matrix Structural Analysis, Eq. 5.116; Cook et al., Sec. 2.4
    for phi = 0): DOFs (u, v, theta) per free node, the massless rotations condensed
    statically."""
    kb = EI / ((1 + phi) * h**3) * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, (4 + phi) * h * h, -6 * h, (2 - phi) * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, (2 - phi) * h * h, -6 * h, (4 + phi) * h * h]])
    N = 3 * (n + 1)
    K = np.zeros((N, N))
    Mv = np.zeros(N)
    for e in range(n):
        a, b = 3 * e, 3 * (e + 1)
        K[np.ix_([a, b], [a, b])] += EA / h * np.array([[1, -1], [-1, 1]])
        idx = [a + 1, a + 2, b + 1, b + 2]
        K[np.ix_(idx, idx)] += kb
        for d in (a, a + 1, b, b + 1):
            Mv[d] += m_node / 2.0
    Mv[3 * n] += tip_mass
    Mv[3 * n + 1] += tip_mass
    Mv[3 * n + 2] += tip_inertia
    free = np.arange(3, N)
    K, Mv = K[np.ix_(free, free)], Mv[free]
    a = np.flatnonzero(Mv > 0)
    b = np.flatnonzero(Mv == 0)
    Kc = K[np.ix_(a, a)] - K[np.ix_(a, b)] @ np.linalg.solve(K[np.ix_(b, b)], K[np.ix_(b, a)])
    return np.sqrt(sla.eigh(Kc, np.diag(Mv[a]), eigvals_only=True))


def test_lumped_bending_chain_with_tip_mass_matches_a_hand_model(tmp_path):
    """A planar CBAR chain, lumped mass, a CONM2 with rotary inertia at the tip: the tip's
    rotation has mass and stays, the other rotations are condensed. Against the hand-built
    lumped model of :func:`hand_lumped_planar_chain` (every mode of the planar model, axial
    and bending). Bound 1e-11: both condense in double precision, the rotation stiffness
    4EI/h against the translations' 12EI/h^3 costs a few digits (8e-13 seen)."""
    n, L = 8, 1.2
    h = L / n
    cards = chain_cards(1, 0.0, L, n) + [card("PBAR", 1, 1, A, IZ, IY, J),
                                         card("MAT1", 1, E, None, NU, RHO),
                                         card("CONM2", 50, n + 1, None, 0.8, 0.0, 0.0, 0.0,
                                              None, 0.0, 0.0, 0.0, 0.0, 0.0, 0.004)]
    write_deck(tmp_path / "b.bdf", cards)
    count = 12
    st, asm, m = modes(clamped_deck_scenario(tmp_path, planar=True), count)
    hand = hand_lumped_planar_chain(n, h, E * IZ, E * A, RHO * A * h, 0.8, 0.004)
    d = rel(m.omega, hand[:count])
    print(f"lumped bending chain with a tip mass against the hand model: {d:.2e}")
    assert d < 1e-11
    assert asm.n == 2 * n + 1  # u and v of every free node, and the tip's rotation


# Nastran's shear factors: PBAR K1 K2 (blank: none), PBEAM K1 K2 (blank: 1.0), and the beam
# library's for PBARL / PBEAML sections (ROD 0.9, TUBE 0.5; modal_db/nastran_sections.py).
STUBBY_PROPS = {
    "PBARL ROD": ("CBAR", lambda r: card("PBARL", 1, 1, None, "ROD", None, None, None, None,
                                         r), 0.9),
    "PBEAML ROD": ("CBEAM", lambda r: card("PBEAML", 1, 1, None, "ROD", None, None, None,
                                           None, r), 0.9),
    "PBAR K1 K2": ("CBAR", lambda r: card("PBAR", 1, 1, math.pi * r**2, math.pi * r**4 / 4,
                                          math.pi * r**4 / 4, math.pi * r**4 / 2, None, None,
                                          *([None] * 8), 0.75, 0.75), 0.75),
    "PBEAM default": ("CBEAM", lambda r: card("PBEAM", 1, 1, math.pi * r**2,
                                              math.pi * r**4 / 4, math.pi * r**4 / 4, 0.0,
                                              math.pi * r**4 / 2), 1.0),
}


@pytest.mark.parametrize("prop", list(STUBBY_PROPS))
def test_stubby_bar_is_nastrans_timoshenko_beam(tmp_path, prop):
    """A stubby clamped round bar (L / r = 10) of six elements, lumped mass, planar: every
    in-plane mode (bending and axial) against the hand-built lumped Timoshenko chain of
    :func:`hand_lumped_planar_chain` with the property's shear factor k (phi = 12 E I /
    (k G A h^2)). Shear matters here: the Euler-Bernoulli chain is more than 5 % stiffer in
    its second mode. Bound 5e-13: both condense the massless rotations in double
    precision (6e-14 seen)."""
    elem, prop_card, k = STUBBY_PROPS[prop]
    r, n = 0.05, 6
    L = 10 * r
    h = L / n
    cards = chain_cards(1, 0.0, L, n, elem=elem) + [prop_card(r),
                                                    card("MAT1", 1, E, None, NU, RHO)]
    write_deck(tmp_path / "b.bdf", cards)
    count = 2 * n
    st, asm, m = modes(clamped_deck_scenario(tmp_path, planar=True), count)
    Ar, Ir, G = math.pi * r**2, math.pi * r**4 / 4, E / (2 * (1 + NU))
    phi = 12 * E * Ir / (k * G * Ar * h * h)
    hand = hand_lumped_planar_chain(n, h, E * Ir, E * Ar, RHO * Ar * h, 0.0, 0.0, phi)
    d = rel(m.omega, hand[:count])
    print(f"stubby {prop} bar against the hand-built Timoshenko chain (k = {k}): {d:.2e}")
    assert d < 5e-13
    rigid = hand_lumped_planar_chain(n, h, E * Ir, E * Ar, RHO * Ar * h, 0.0, 0.0)
    assert rigid[1] / hand[1] > 1.05


def hand_coupled_planar_chain(n: int, h: float, EI: float, EA: float, rhoA: float,
                              phi: float = 0.0) -> np.ndarray:
    """Circular frequencies of a clamped planar chain with Nastran's coupled mass as the
    reader documents it: the consistent mass of the cubic bending shapes, rhoA h / 420 [[156,
    22h, 54, -13h], [22h, 4h^2, 13h, -3h^2], ...] (Przemieniecki, Eq. 11.41 with phi = 0;
    Cook et al., Sec. 11.3) and of the linear axial shapes, rhoA h / 6 [[2, 1], [1, 2]],
    whatever the stiffness' shear parameter phi (Przemieniecki, Eq. 5.116), assembled here."""
    kb = EI / ((1 + phi) * h**3) * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, (4 + phi) * h * h, -6 * h, (2 - phi) * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, (2 - phi) * h * h, -6 * h, (4 + phi) * h * h]])
    mb = rhoA * h / 420 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    N = 3 * (n + 1)
    K, M = np.zeros((N, N)), np.zeros((N, N))
    for e in range(n):
        a, b = 3 * e, 3 * (e + 1)
        K[np.ix_([a, b], [a, b])] += EA / h * np.array([[1, -1], [-1, 1]])
        M[np.ix_([a, b], [a, b])] += rhoA * h / 6 * np.array([[2, 1], [1, 2]])
        idx = [a + 1, a + 2, b + 1, b + 2]
        K[np.ix_(idx, idx)] += kb
        M[np.ix_(idx, idx)] += mb
    free = np.arange(3, N)
    return np.sqrt(sla.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True))


@pytest.mark.parametrize("prop, k", [("PBAR", None), ("PBARL ROD", 0.9)])
def test_coupled_mass_chain_matches_a_hand_model(tmp_path, prop, k):
    """PARAM,COUPMASS,1 on a clamped planar CBAR chain, against the hand-built consistent
    mass chain of :func:`hand_coupled_planar_chain` (independent of modal_db.beams, which the
    reader uses): a PBAR without shear factors (Euler-Bernoulli) and a stubby PBARL ROD (L / r
    = 10, shear factor 0.9 in the stiffness, none in the mass). Every in-plane mode. Bound
    5e-12: no condensation, the eigen-solver's round-off (5e-13 seen)."""
    r, n = 0.05, 6
    L = 10 * r
    h = L / n
    Ar, Ir = math.pi * r**2, math.pi * r**4 / 4
    prop_card = (card("PBAR", 1, 1, Ar, Ir, Ir, 2 * Ir) if prop == "PBAR" else
                 card("PBARL", 1, 1, None, "ROD", None, None, None, None, r))
    cards = [card("PARAM", "COUPMASS", 1)] + chain_cards(1, 0.0, L, n) + [
        prop_card, card("MAT1", 1, E, None, NU, RHO)]
    write_deck(tmp_path / "b.bdf", cards)
    count = 3 * n
    st, asm, m = modes(clamped_deck_scenario(tmp_path, planar=True), count)
    phi = 0.0 if k is None else 12 * E * Ir / (k * E / (2 * (1 + NU)) * Ar * h * h)
    hand = hand_coupled_planar_chain(n, h, E * Ir, E * Ar, RHO * Ar, phi)
    d = rel(m.omega, hand[:count])
    print(f"coupled {prop} chain against the hand-built consistent mass chain: {d:.2e}")
    assert d < 5e-12


def _bar_J(a: float, t: float) -> float:
    """Roark's Formulas, 7th ed., Table 10.7, case 4 (a >= t the rectangle's sides)."""
    return a * t**3 * (1 / 3 - 0.21 * (t / a) * (1 - t**4 / (12 * a**4)))


_BOX_A = 0.1 * 0.06 - 0.084 * 0.05  # 0.1 x 0.06 outside, walls 5 (top, bottom) and 8 thick
_I_A = 2 * 0.1 * 0.01 + 0.18 * 0.006  # flanges 100 x 10, web 6 x 180, h 200 (mm)


@pytest.mark.parametrize("section, dims, A_, I1_, I2_, J_, k1, k2", [
    ("ROD", (0.02,), math.pi * 0.02**2, math.pi * 0.02**4 / 4, math.pi * 0.02**4 / 4,
     math.pi * 0.02**4 / 2, 0.9, 0.9),
    ("TUBE", (0.02, 0.016), math.pi * (0.02**2 - 0.016**2), math.pi * (0.02**4 - 0.016**4) / 4,
     math.pi * (0.02**4 - 0.016**4) / 4, math.pi * (0.02**4 - 0.016**4) / 2, 0.5, 0.5),
    # 0.03 wide (z), 0.05 high (y): the stiff plane is plane 1.
    ("BAR", (0.03, 0.05), 0.0015, 0.03 * 0.05**3 / 12, 0.05 * 0.03**3 / 12,
     _bar_J(0.05, 0.03), 5 / 6, 5 / 6),
    ("BOX", (0.1, 0.06, 0.005, 0.008), _BOX_A, (0.1 * 0.06**3 - 0.084 * 0.05**3) / 12,
     (0.06 * 0.1**3 - 0.05 * 0.084**3) / 12,
     2 * 0.005 * 0.008 * 0.092**2 * 0.055**2 / (0.1 * 0.008 + 0.06 * 0.005 - 0.008**2
                                                 - 0.005**2),
     2 * 0.008 * 0.05 / _BOX_A, 2 * 0.005 * 0.084 / _BOX_A),
    ("I", (0.2, 0.1, 0.1, 0.006, 0.01, 0.01), _I_A,
     (0.1 * 0.2**3 - 0.094 * 0.18**3) / 12, (2 * 0.01 * 0.1**3 + 0.18 * 0.006**3) / 12,
     (2 * 0.1 * 0.01**3 + 0.19 * 0.006**3) / 3, 0.006 * 0.18 / _I_A,
     2 * 0.094 * 0.01 / _I_A)])
def test_library_sections_equal_their_pbar(tmp_path, section, dims, A_, I1_, I2_, J_, k1, k2):
    """A PBARL (CBAR) and a PBEAML (CBEAM) section of the library against the PBAR and PBEAM
    of its area, second moments, torsion constant and shear factors worked by hand from the
    QRG figure's dimensions (Roark's Formulas, 7th ed., Table A.1 and Table 10.7; the thin
    walls' shear factors, modal_db/nastran_sections.py), coupled mass: every mode of the 3D
    clamped chain, so I1 and K1 must reach plane 1 and I2, K2 plane 2. Bound 1e-13: the same
    element matrices from the same numbers, up to the round-off of the formulas (1.2e-14
    seen)."""
    def run(folder: Path, elem: str, prop: str) -> np.ndarray:
        folder.mkdir()
        cards = [card("PARAM", "COUPMASS", 1)] + chain_cards(1, 0.0, 0.6, 4, elem=elem)
        write_deck(folder / "b.bdf", cards + [prop, card("MAT1", 1, E, None, NU, RHO)])
        return modes(clamped_deck_scenario(folder), 12)[2].omega

    pad = [None] * 4
    by_dims = {"CBAR": card("PBARL", 1, 1, None, section, *pad, *dims),
               "CBEAM": card("PBEAML", 1, 1, None, section, *pad, *dims)}
    by_values = {"CBAR": card("PBAR", 1, 1, A_, I1_, I2_, J_, None, None, *([None] * 8), k1,
                              k2),
                 "CBEAM": card("PBEAM", 1, 1, A_, I1_, I2_, 0.0, J_, 0.0, *([None] * 8),
                               k1, k2)}
    worst = 0.0
    for elem in ("CBAR", "CBEAM"):
        a = run(tmp_path / f"{elem}-dims", elem, by_dims[elem])
        b = run(tmp_path / f"{elem}-values", elem, by_values[elem])
        worst = max(worst, rel(a, b))
    print(f"{section} sections against their PBAR / PBEAM (k = {k1:.4g}, {k2:.4g}): "
          f"{worst:.2e}")
    assert worst < 1e-13


@pytest.mark.parametrize("elem", ["CBAR", "CBEAM"])
def test_a_product_of_inertia_equals_the_principal_axes_bar(tmp_path, elem):
    """A PBAR or PBEAM with I12 != 0 (element axes not principal) against the same bar given
    in its principal axes: the property of the principal moments I1', I2' with the
    orientation vector turned by theta about the bar, tan 2 theta = 2 I12 / (I1 - I2) (I1' =
    I1 c^2 + I2 s^2 + 2 I12 s c, I2' = I1 s^2 + I2 c^2 - 2 I12 s c), coupled mass: every
    mode of the 3D clamped chain, and each mode's tip displacement direction (the
    frequencies alone do not see the sign of theta). A PBAR's K1, K2 are ignored where I12
    != 0 (pyNastran reads them so); the PBEAM has K1 = K2 = 0.8 (the same in every direction,
    so it turns with the axes). And a PBARL L against the PBAR of its section's numbers (the
    reader's wiring). Bound 1e-10: element matrices equal to round-off, the lowest
    eigenvalues and their vectors to the solver's (4e-14 seen; the principal axes turned the
    other way give 0.29)."""
    from modal_db.nastran_sections import library_section

    I1, I2, I12 = 5e-8, 2e-8, -1.5e-8
    th = 0.5 * math.atan2(2 * I12, I1 - I2)
    c, s = math.cos(th), math.sin(th)
    I1p, I2p = I1 * c * c + I2 * s * s + 2 * I12 * s * c, I1 * s * s + I2 * c * c - 2 * I12 * s * c

    def run(folder: Path, prop: str, v, kind: str = elem):
        folder.mkdir()
        cards = [card("PARAM", "COUPMASS", 1)] + chain_cards(1, 0.0, 0.6, 4, elem=kind, v=v)
        write_deck(folder / "b.bdf", cards + [prop, card("MAT1", 1, E, None, NU, RHO)])
        scen = clamped_deck_scenario(folder)
        scen.write_text(scen.read_text() + '\n[points.tip]\nbody = "B"\ngrid = 5\n')
        st, asm, m = modes(scen, 12)
        return m, point_map(st, asm, "tip")[:3] @ m.shapes

    pad = [None] * 8

    def prop(i1, i2, i12):
        if elem == "CBAR":
            return card("PBAR", 1, 1, A, i1, i2, J, None, None, *pad, None, None, i12)
        return card("PBEAM", 1, 1, A, i1, i2, i12, J, 0.0, *pad, 0.8, 0.8)

    ma, ua = run(tmp_path / "i12", prop(I1, I2, I12), (0.0, 1.0, 0.0))
    mb, ub = run(tmp_path / "principal", prop(I1p, I2p, 0.0), (0.0, c, s))
    worst = rel(ma.omega, mb.omega)
    # The tip's translation, mode by mode, up to each mode's sign (torsion modes, which do
    # not move it, left out).
    moving = np.linalg.norm(ub, axis=0) > 1e-6 * np.abs(ub).max()
    cos = np.abs(np.sum(ua * ub, axis=0)) / (np.linalg.norm(ua, axis=0)
                                             * np.linalg.norm(ub, axis=0) + 1e-300)
    worst = max(worst, float(np.max(1.0 - cos[moving])))
    ell = library_section("L", (0.08, 0.1, 0.008, 0.006))
    a = run(tmp_path / "pbarl", card("PBARL", 1, 1, None, "L", None, None, None, None, 0.08,
                                     0.1, 0.008, 0.006), (0.0, 1.0, 0.0), "CBAR")[0]
    b = run(tmp_path / "pbar", card("PBAR", 1, 1, ell.A, ell.I1, ell.I2, ell.J, None, None,
                                    *pad, None, None, ell.I12), (0.0, 1.0, 0.0), "CBAR")[0]
    worst = max(worst, rel(a.omega, b.omega))
    print(f"I12 bars against the principal-axes bar and the L's PBAR: {worst:.1e}")
    assert worst < 1e-10


@pytest.mark.parametrize("coupled", [False, True])
def test_crod_truss_matches_a_hand_assembled_truss(tmp_path, coupled):
    """A CROD truss tower (a triangular prism braced on its faces, an apex above) held by an
    RBE2 (CM 123) from the root grid to its base triangle: the truss nodes have no rotations
    (none stiff, none with mass: eliminated), the base nodes' free rotations are relative
    scalars without stiffness (eliminated too). Against the truss assembled here: k = EA/L
    n n^T per rod, mass rho A L / 2 per end (lumped) or rho A L / 6 [[2, 1], [1, 2]] in each
    direction (coupled; Cook et al., Sec. 11.3). Bound 1e-13: the same matrices, summed in
    another order (9e-15 seen)."""
    r, H = 0.5, 0.8
    ang = 2 * np.pi * np.arange(3) / 3
    base = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(3)], axis=1)
    xyz = np.concatenate([base, base + [0.0, 0.0, H], [[0.0, 0.0, 1.8 * H]]])
    rods = [(i, i + 3) for i in range(3)] + [((i + 1) % 3, i + 3) for i in range(3)]
    rods += [(3 + i, 3 + (i + 1) % 3) for i in range(3)] + [(3 + i, 6) for i in range(3)]
    Ar = 2e-4
    cards = ([card("PARAM", "COUPMASS", 1)] if coupled else [])
    cards += [card("GRID", 100, None, 0.0, 0.0, 0.0)]
    cards += [card("GRID", i + 1, None, *map(float, x)) for i, x in enumerate(xyz)]
    cards += [card("CROD", 10 + k, 1, a + 1, b + 1) for k, (a, b) in enumerate(rods)]
    cards += [card("PROD", 1, 1, Ar), card("MAT1", 1, E, None, NU, RHO),
              card("RBE2", 200, 100, 123, 1, 2, 3)]
    write_deck(tmp_path / "b.bdf", cards)
    count = 6
    st, asm, m = modes(clamped_deck_scenario(tmp_path, root=100), count)
    K = np.zeros((21, 21))
    M = np.zeros((21, 21))
    for a, b in rods:
        d = xyz[b] - xyz[a]
        Lr = np.linalg.norm(d)
        nn = np.outer(d, d) / Lr**2
        ia, ib = slice(3 * a, 3 * a + 3), slice(3 * b, 3 * b + 3)
        for (i, j), s in (((ia, ia), 1), ((ib, ib), 1), ((ia, ib), -1), ((ib, ia), -1)):
            K[i, j] += s * E * Ar / Lr * nn
        mr = RHO * Ar * Lr
        if coupled:
            for (i, j), s in (((ia, ia), 2), ((ib, ib), 2), ((ia, ib), 1), ((ib, ia), 1)):
                M[i, j] += s * mr / 6 * np.eye(3)
        else:
            M[ia, ia] += mr / 2 * np.eye(3)
            M[ib, ib] += mr / 2 * np.eye(3)
    free = np.arange(9, 21)
    hand = np.sqrt(sla.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True))
    d = rel(m.omega, hand[:count])
    print(f"CROD truss ({'coupled' if coupled else 'lumped'}) against the hand truss: {d:.2e}")
    assert d < 1e-13
    assert asm.n == 12  # the free nodes' translations only


# ---------------------------------------------------------------------------------------------
# Units


def unit_deck(path: Path, L: float, F: float, T: float, wtmass: float = 1.0) -> None:
    """The deck of :func:`test_cbar_deck_equals_toml_beams` (bars, a payload CONM2, a hinge
    RBE2 + CELAS2) with every number in the unit system of length L m, force F N and time T s;
    with ``wtmass``, the mass numbers are divided by it (PARAM,WTMASS multiplies them back)."""
    mu = F * T**2 / L * wtmass  # kg per deck mass unit (a pound-mass: 0.45359237 kg)
    stress, dens = F / L**2, mu / L**3
    cards = [card("PARAM", "COUPMASS", 1)]
    if wtmass != 1.0:
        cards.append(card("PARAM", "WTMASS", wtmass))
    cards += [card("GRID", 1 + i, None, 0.3 * i / L, 0.0, 0.0) for i in range(4)]
    cards += [card("GRID", 40 + i, None, (0.9 + 0.3 * i) / L, 0.0, 0.0) for i in range(3)]
    cards += [card("CBAR", 1 + i, 1, 1 + i, 2 + i, 0.0, 1.0, 0.0) for i in range(3)]
    cards += [card("CBAR", 10 + i, 1, 40 + i, 41 + i, 0.0, 1.0, 0.0) for i in range(2)]
    cards += [card("PBAR", 1, 1, A / L**2, IZ / L**4, IY / L**4, J / L**4),
              card("MAT1", 1, E / stress, None, NU, RHO / dens),
              card("CONM2", 90, 42, None, 3.0 / mu, 0.0, 0.1 / L, 0.05 / L, None,
                   0.02 / (mu * L**2), 0.0, 0.03 / (mu * L**2), 0.0, 0.0, 0.04 / (mu * L**2)),
              card("RBE2", 80, 4, 12345, 40), card("CELAS2", 81, 40.0 / (F * L), 4, 6, 40, 6),
              card("CELAS2", 82, 2e5 / (F / L), 4, 1, 40, 1)]
    # (CELAS2 82 is a translational spring in parallel with the RBE2's component 1: it is
    # constrained away, but its units are converted all the same.)
    write_deck(path, cards)


@pytest.mark.parametrize("system", ["in-lbf-s", "in-lbm-s WTMASS", "mm-t-s", "factors",
                                    "factors with mass"])
def test_deck_units_mixed_with_si_bodies(tmp_path, system):
    """The same deck in in-lbf-s (and in pound-mass with PARAM,WTMASS = 1/386.0886), mm-t-s
    and explicit factors, behind an SI TOML beam, against the deck in SI. Bound 1e-10: the
    converted numbers carry every digit; what differs is round-off, amplified as in
    :func:`test_cbar_deck_equals_toml_beams` (2e-11 seen)."""
    inch, lbf = 0.0254, 4.4482216152605
    units = {"in-lbf-s": ('"in-lbf-s"', inch, lbf, 1.0, 1.0),
             "in-lbm-s WTMASS": ('"in-lbf-s"', inch, lbf, 1.0, 0.45359237 / (lbf / inch)),
             "mm-t-s": ('"mm-t-s"', 1e-3, 1.0, 1.0, 1.0),
             "factors": ("{ length = 0.0254, force = 4.4482216152605, time = 1.0 }", inch, lbf,
                         1.0, 1.0),
             "factors with mass": ("{ length = 1e-3, mass = 1e3, time = 1.0 }", 1e-3, 1.0, 1.0,
                                   1.0)}[system]
    text, L, F, T, wt = units
    unit_deck(tmp_path / "si.bdf", 1.0, 1.0, 1.0)
    unit_deck(tmp_path / "b2.bdf", L, F, T, wt)
    wrist = WRIST_TOML.format(at="grid = 42")
    (tmp_path / "si.toml").write_text(TOML_HEAD + B2_DECK.replace('"b2.bdf"', '"si.bdf"')
                                      + wrist)
    (tmp_path / "u.toml").write_text(TOML_HEAD + B2_DECK.replace('"SI"', text) + wrist)
    worst = 0.0
    for q in ((30.0, 20.0), (80.0, -40.0)):
        _, _, ma = modes(tmp_path / "si.toml", 10, q)
        _, _, mb = modes(tmp_path / "u.toml", 10, q)
        worst = max(worst, rel(mb.frequencies_hz, ma.frequencies_hz))
    print(f"deck in {system} against the deck in SI: {worst:.2e}")
    assert worst < 1e-10


def test_ignored_cards_are_reported(tmp_path, capsys):
    """SPCs, loads, eigen-method cards, a PBUSH's damping and other parameters are read,
    ignored and reported, one note each, before the mode table."""
    bar_deck(tmp_path / "b.bdf", extra=[card("SPC1", 1, 123456, 1), card("SPC1", 1, 3, 2),
                                        card("EIGRL", 7, None, None, 6),
                                        card("FORCE", 9, 6, None, 1.0, 0.0, 0.0, 1.0),
                                        card("PARAM", "POST", -1),
                                        card("CBUSH", 20, 21, 5, 6, 0.0, 1.0, 0.0),
                                        card("PBUSH", 21, "K", 1.0e3, *([None] * 6), "B",
                                             0.5)])
    assert modal_db(["modes", str(clamped_deck_scenario(tmp_path))]) == 0
    out = capsys.readouterr().out.splitlines()
    notes = [ln for ln in out if ln.startswith("note:")]
    assert notes == [
        "note: b.bdf: 2 SPC1 ignored: boundary conditions come from the scenario's joints",
        "note: b.bdf: 1 EIGRL ignored: the scenario's [analysis] and [database] say how many "
        "modes",
        "note: b.bdf: 1 FORCE ignored: loads come from the scenario's [loads]",
        "note: b.bdf: the damping (B, GE) of 1 PBUSH(es) ignored (PBUSH 21, ...): the "
        "scenario's damping applies",
        "note: b.bdf: PARAM POST ignored"], notes


# ---------------------------------------------------------------------------------------------
# A published MSC Nastran run

# MSC Nastran 2005 r2, SOL 103, of the deck models/beam_modes/cbar_cbeam.blk of pyNastran's
# repository (github.com/SteveDoyle2/pyNastran, models/beam_modes/beam_modes.f06): the
# CYCLES column of its real eigenvalue table, Hz, and its grid point weight generator (mass,
# centre of mass x, inertia about the centre of mass, reference point 0).
BEAM_MODES_F06_HZ = [4.566603e2, 4.566603e2, 2.674587e3, 2.674587e3, 3.554923e3, 4.507487e3,
                     6.626104e3, 6.626104e3, 1.111158e4, 1.111158e4]
BEAM_MODES_F06_GPWG = (2.610514e-2, 5.496071, (3.765757e-3, 2.607946e-1, 2.607946e-1))


def test_published_msc_nastran_beam_modes_run(tmp_path):
    """The beam deck of pyNastran's models/beam_modes (nine CBARs with a PBARL ROD, one
    CBEAM with a PBEAML ROD, r = 1, 1 long each, MAT1 E = 3e7, G = 1.1628e7, rho =
    7.4851e-4, a CONM2 at the tip; Nastran's default lumped mass), written here card by card,
    against the run MSC Nastran 2005 r2 printed for it: its first ten frequencies (the
    bending pairs need the ROD's shear factor 0.9, which that run's derived PBAR shows, the
    torsion mode the CBEAM's lumped torsional inertia) and its grid point weight generator
    (the CBEAM's torsional inertia rho J L in Ixx). The deck's unconnected GRID 12 and unused
    PROD stay in. Bound 1e-6: the f06 prints seven significant digits, half a unit of the
    last is up to 5e-7 of the value (4.6e-7 and 2.7e-7 seen)."""
    cards = [card("GRID", i + 1, None, float(i), 0.0, 0.0) for i in range(11)]
    cards += [card("GRID", 12, None, 5.49607, 0.0, 0.0)]
    cards += [card("CBAR", i + 1, 1, i + 1, i + 2, 0.0, 1.0, 0.0) for i in range(9)]
    cards += [card("CBEAM", 10, 3, 10, 11, 0.0, 1.0, 0.0),
              card("CONM2", 21, 11, 0, 2.59e-3, 0.0, 0.0, 0.0, None, 2.59e-3, 0.0, 2.59e-3,
                   0.0, 0.0, 2.59e-3),
              card("MAT1", 2, 3.0e7, 1.1628e7, 0.29, 7.4851e-4, 0.0, None, 0.0),
              card("PBARL", 1, 2, "MSCBML0", "ROD", None, None, None, None, 1.0, 0.0),
              card("PROD", 2, 2, 1.0),
              card("PBEAML", 3, 2, "MSCBML0", "ROD", None, None, None, None, 1.0, 0.0),
              card("SPC", 1, 1, 123456, 0.0), card("EIGRL", 1, None, None, 10)]
    write_deck(tmp_path / "b.bdf", cards)
    st, asm, m = modes(clamped_deck_scenario(tmp_path), 10)
    d = rel(m.frequencies_hz, BEAM_MODES_F06_HZ)
    mass, c, Ic = rigid_inertia(st.meshes["B"])
    gm, gx, gI = BEAM_MODES_F06_GPWG
    dm = max(rel([mass, c[0]], [gm, gx]), rel(np.diag(Ic), gI))
    print(f"the beam_modes deck against its MSC Nastran 2005 run: frequencies {d:.1e}, "
          f"weight generator {dm:.1e}")
    assert d < 1e-6 and dm < 1e-6


# ---------------------------------------------------------------------------------------------
# The shipped boom deck (scenarios/nastran_boom_unfold.toml)

INCH, LBF = 0.0254, 4.4482216152605
MASS_UNIT = LBF / INCH  # kg per lbf s^2 / in
BOOM = Path(__file__).resolve().parent.parent / "scenarios"


def shipped_boom(tmp_path: Path, coupled: bool) -> Path:
    import shutil
    shutil.copytree(BOOM / "nastran", tmp_path / "nastran")
    scen = tmp_path / "boom.toml"
    scen.write_text((BOOM / "nastran_boom_unfold.toml").read_text())
    if coupled:
        deck = tmp_path / "nastran" / "boom.bdf"
        deck.write_text(deck.read_text().replace("BEGIN BULK\n", "BEGIN BULK\nPARAM,COUPMASS,1\n"))
    return scen


def test_shipped_boom_deck_equals_toml_with_coupled_mass(tmp_path):
    """The shipped deck with PARAM,COUPMASS,1 against the boom written as a TOML beam with
    its numbers converted by hand (inch, lbf s^2/in, psi to SI; the box section of
    boom_properties.bdf) and point masses for the two CONM2s (the sensor at the RBE2's plate
    plus its own offset). Bound 1e-9 as in :func:`test_cbar_deck_equals_toml_beams`."""
    deck_scen = shipped_boom(tmp_path, coupled=True)
    text = (BOOM / "nastran_boom_unfold.toml").read_text()
    psi, dens = LBF / INCH**2, MASS_UNIT / INCH**3
    beam = f"""[bodies.boom]
type = "beam"
length = {120 * INCH}
elements = 12
area = {0.66 * INCH**2}
iz = {0.3682 * INCH**4}
iy = {0.23295 * INCH**4}
torsion_constant = {0.4288 * INCH**4}
youngs_modulus = {1.0e7 * psi}
poisson_ratio = 0.33
density = {2.54e-4 * dens}

[point_masses.box]
body = "boom"
at = [{60 * INCH}, 0.0, {3 * INCH}]
mass = {0.05 * MASS_UNIT}
inertia = [{0.12 * MASS_UNIT * INCH**2}, {0.2 * MASS_UNIT * INCH**2}, {0.15 * MASS_UNIT * INCH**2}]

[point_masses.sensor]
body = "boom"
at = [{124 * INCH}, 0.0, {4.5 * INCH}]
mass = {0.02 * MASS_UNIT}
inertia = [{0.03 * MASS_UNIT * INCH**2}, {0.03 * MASS_UNIT * INCH**2}, {0.04 * MASS_UNIT * INCH**2}]

"""
    i, j = text.index("[bodies.boom]"), text.index("[joints.root]")
    toml = text[:i] + beam + text[j:]
    toml = toml.replace("grid = 101", f"at = [{124 * INCH}, 0.0, {4 * INCH}]").replace(
        "grid = 7", f"at = [{60 * INCH}, 0.0, 0.0]")
    toml_scen = tmp_path / "toml.toml"
    toml_scen.write_text(toml)
    worst = 0.0
    for q in ((90.0,), (45.0,), (0.0,)):
        _, _, ma = modes(toml_scen, 6, q)
        _, _, mb = modes(deck_scen, 6, q)
        worst = max(worst, rel(mb.frequencies_hz, ma.frequencies_hz))
    print(f"shipped boom deck (coupled mass) against its TOML rewrite: {worst:.2e}")
    assert worst < 1e-9


def test_shipped_boom_mass_properties(tmp_path):
    """The shipped deck as it is (lumped mass): its mass, centre of mass and inertia about it
    (the rigid body Pinocchio carries) against the cards summed by hand: half of each bar's
    rho A L at its two grids, the two CONM2s at their grid plus offset with their own inertia.
    Bound 1e-12: the same sums in another order."""
    from modal_db.bodies import rigid_inertia
    st = build_structure(load_scenario(shipped_boom(tmp_path, coupled=False)))
    m, c, Ic = rigid_inertia(st.meshes["boom"])
    rhoA = 2.54e-4 * 0.66  # lbf s^2/in per in
    pts = [(10.0 * k, 0.0, 0.0) for k in range(13)]
    masses = [rhoA * 10.0 * (0.5 if k in (0, 12) else 1.0) for k in range(13)]
    inert = [np.zeros((3, 3))] * 13
    pts += [(60.0, 0.0, 3.0), (124.0, 0.0, 4.5)]
    masses += [0.05, 0.02]
    inert += [np.diag([0.12, 0.2, 0.15]), np.diag([0.03, 0.03, 0.04])]
    x = np.array(pts)
    mk = np.array(masses)
    M = mk.sum()
    cg = (mk[:, None] * x).sum(axis=0) / M
    r = x - cg
    I = sum(Ik + mi * (np.dot(ri, ri) * np.eye(3) - np.outer(ri, ri))
            for Ik, mi, ri in zip(inert, mk, r))
    assert abs(m / (M * MASS_UNIT) - 1) < 1e-12
    np.testing.assert_allclose(c, cg * INCH, rtol=0, atol=1e-12 * 120 * INCH)
    np.testing.assert_allclose(Ic, I * MASS_UNIT * INCH**2, rtol=0,
                               atol=1e-12 * np.abs(I).max() * MASS_UNIT * INCH**2)


def test_free_floating_deck_equals_toml_beams(tmp_path):
    """A free-floating structure whose root body is a deck (PARAM,COUPMASS,1) against the
    TOML beam: the six rigid-body modes are kept apart and the elastic ones agree. Bound
    1e-12: one body, no configuration, the matrices' round-off only (7e-14 seen)."""
    bar_deck(tmp_path / "b2.bdf")
    free = '[base]\ntype = "free"\n\n[analysis]\nmodes = 8\n'
    joint = '\n[joints.root]\ntype = "fixed"\nparent = "base"\nchild = "B2"\n'
    toml = free + B2_BEAM + joint
    deck = free + B2_DECK + joint
    d = compare(tmp_path, toml, deck, count=8, angles=((),))
    print(f"free-floating deck against the TOML beam: {d:.2e}")
    assert d < 1e-12


# ---------------------------------------------------------------------------------------------
# Offsets and pin flags


OFFSET_TOML = f"""
[base]
type = "clamped"

[analysis]
modes = 12

[bodies.B1]
type = "beam"
length = 2.0
elements = 6
area = {A}
iy = {IY}
iz = {IZ}
torsion_constant = {J}
youngs_modulus = {E}
poisson_ratio = {NU}
density = {RHO}

[joints.root]
type = "fixed"
parent = "base"
child = "B1"

[joints.elbow]
type = "fixed"
parent = "B1"
child = "B2"
at = [2.0, 0.1, 0.0]
{B2_BEAM}
[point_masses.payload]
body = "B2"
at = [1.5, -0.1, 0.0]
mass = 3.0
inertia = [0.02, 0.03, 0.04]

[points.tip]
body = "B2"
at = [1.5, -0.1, 0.0]
"""


def test_offsets_equal_toml_rigid_arms(tmp_path):
    """Bar offsets WA, WB (OFFT blank: the grids' displacement system, basic): a deck of two
    chains, the second starting 0.1 m off the first's tip grid (WA of its first CBAR) and
    ending 0.1 m off a tip grid with a CONM2 (WB of its last), coupled mass; against the TOML
    model of the same structure, a fixed joint 0.1 m off the first beam's tip (a rigid arm
    to its nearest node) and a point mass 0.1 m off the second's tip (the same). Compared:
    every frequency and each mode's displacement of the tip grid. Bound 1e-9 (the issue asks
    1e-8; 1.4e-10 seen), the round-off of the lowest eigenvalues as in
    test_cbar_deck_equals_toml_beams."""
    cards = [card("PARAM", "COUPMASS", 1)] + chain_cards(1, 0.0, 2.0, 6)
    cards += [card("GRID", 20 + i, None, 2.0 + 0.3 * i, 0.1, 0.0) for i in range(1, 5)]
    cards += [card("GRID", 30, None, 3.5, 0.0, 0.0)]
    v = (0.0, 1.0, 0.0)
    cards += [card("CBAR", 20, 1, 7, 21, *v, None, None, None, 0.0, 0.1, 0.0)]
    cards += [card("CBAR", 20 + i, 1, 20 + i, 21 + i, *v) for i in range(1, 4)]
    cards += [card("CBAR", 24, 1, 24, 30, *v, None, None, None, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0)]
    cards += [card("PBAR", 1, 1, A, IZ, IY, J), card("MAT1", 1, E, None, NU, RHO),
              card("CONM2", 90, 30, None, 3.0, 0.0, 0.0, 0.0, None, 0.02, 0.0, 0.03, 0.0,
                   0.0, 0.04)]
    write_deck(tmp_path / "b.bdf", cards)
    deck = clamped_deck_scenario(tmp_path)
    deck.write_text(deck.read_text() + '\n[points.tip]\nbody = "B"\ngrid = 30\n')
    toml = tmp_path / "toml.toml"
    toml.write_text(OFFSET_TOML)
    sa, asma, ma = modes(toml, 12, ())
    sb, asmb, mb = modes(deck, 12, ())
    worst = rel(mb.frequencies_hz, ma.frequencies_hz)
    ua = point_map(sa, asma, "tip")[:3] @ ma.shapes
    ub = point_map(sb, asmb, "tip")[:3] @ mb.shapes
    s = np.sign(np.sum(ua * ub, axis=0))
    worst = max(worst, float(np.abs(ub * s - ua).max() / np.abs(ua).max()))
    print(f"offset deck against the TOML rigid arms: {worst:.2e}")
    assert worst < 1e-9


def skew_offset_deck(path: Path, offt: str, wa, wb) -> Path:
    """A clamped chain of two CBARs in the x-y plane along (0.6, 0.8, 0) (orientation vector
    basic z), the second from grid 3 to grid 4 with offsets ``wa``, ``wb`` in the systems
    ``offt`` names, a CONM2 at 4; lumped mass."""
    path.mkdir()
    u = np.array([0.6, 0.8, 0.0])
    cards = [card("GRID", 1 + i, None, *(0.5 * i * u)) for i in range(3)]
    cards += [card("GRID", 4, None, *(1.4 * u + [0.0, 0.0, 0.05]))]
    v = (0.0, 0.0, 1.0)
    cards += [card("CBAR", 1, 1, 1, 2, *v), card("CBAR", 2, 1, 2, 3, *v),
              card("CBAR", 3, 1, 3, 4, *v, offt, None, None, *wa, *wb)]
    cards += [card("PBAR", 1, 1, A, IZ, IY, J), card("MAT1", 1, E, None, NU, RHO),
              card("CONM2", 90, 4, None, 2.0, 0.0, 0.0, 0.0, None, 0.01, 0.0, 0.01, 0.0,
                   0.0, 0.01)]
    write_deck(path / "b.bdf", cards)
    return clamped_deck_scenario(path)


def test_offsets_in_the_offset_system_equal_their_basic_components(tmp_path):
    """OFFT GOO, BOG, GGO: offsets in the offset system (x from GA to GB, y the orientation
    vector made normal to it, z = x cross y; QRG, CBAR, Remark 8) against the same deck with
    the offsets' basic components worked out here (GGG). Grids 3 and 4 are (0.24, 0.32, 0.05)
    apart, so the offset system is turned about every basic axis. Bound 1e-10: the offsets
    agree to round-off (1e-17 m), the lowest eigenvalues of the condensed lumped model to the
    eigen-solver's (1.3e-12 seen; the offset system's y and z swapped give 0.13)."""
    x = np.array([0.24, 0.32, 0.05])
    x /= np.linalg.norm(x)
    v = np.array([0.0, 0.0, 1.0])
    y = v - (v @ x) * x
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    wa_o, wb_o = np.array([0.0, 0.03, -0.02]), np.array([0.01, -0.04, 0.02])
    wa_b, wb_b = wa_o @ np.array([x, y, z]), wb_o @ np.array([x, y, z])
    ref = modes(skew_offset_deck(tmp_path / "ggg", "GGG", wa_b, wb_b), 10, ())[2]
    worst = 0.0
    for offt, wa, wb in (("GOO", wa_o, wb_o), ("BOG", wa_o, wb_b), ("GGO", wa_b, wb_o)):
        got = modes(skew_offset_deck(tmp_path / offt, offt, wa, wb), 10, ())[2]
        worst = max(worst, rel(got.frequencies_hz, ref.frequencies_hz))
    print(f"offsets in the offset system against their basic components: {worst:.2e}")
    assert worst < 1e-10


def pinned_triangle(path: Path, pins: bool) -> Path:
    """A clamped triangle frame in the x-y plane, lumped mass: a chain 1-2-3 along x, a bar
    3-6 along y and a diagonal 6 -> 1. With ``pins`` the diagonal's end A (at the clamped
    grid 1) is released in all rotations (PA = 456) and its end B (at 6) about z (PB = 6);
    without, the same releases are made by coincident grids 11 and 61 tied to 1 and 6 by
    RBE2s in CM 123 and 12345 (the diagonal's orientation vector is in the plane, so its
    element z is the basic z)."""
    path.mkdir()
    cards = chain_cards(1, 0.0, 1.0, 2) + [card("GRID", 6, None, 1.0, 0.5, 0.0),
                                           card("CBAR", 3, 1, 3, 6, 1.0, 0.0, 0.0)]
    if pins:
        cards += [card("CBAR", 4, 1, 1, 6, 0.0, 1.0, 0.0, None, 456, 6)]
    else:
        cards += [card("GRID", 11, None, 0.0, 0.0, 0.0), card("GRID", 61, None, 1.0, 0.5, 0.0),
                  card("RBE2", 80, 1, 123, 11), card("RBE2", 81, 6, 12345, 61),
                  card("CBAR", 4, 1, 11, 61, 0.0, 1.0, 0.0)]
    cards += [card("PBAR", 1, 1, A, IZ, IY, J), card("MAT1", 1, E, None, NU, RHO),
              card("CONM2", 90, 6, None, 2.0)]
    write_deck(path / "b.bdf", cards)
    return clamped_deck_scenario(path)


def test_pin_flags_equal_released_dofs(tmp_path):
    """Pin flags PA, PB on a lumped triangle frame against the same frame with the releases
    made by coincident grids and RBE2s (an RBE2 leaves its dependent free in the components
    it does not list: test_rbe2_celas_hinge_equals_an_elastic_joint holds that against a
    TOML joint): every frequency (the translations of grids 2, 3 and 6). The pins matter:
    without them the frame is more than 1 % stiffer. Bound 5e-12: two condensations of the
    same massless rotations, the element's and the body's (6e-13 seen)."""
    a = modes(pinned_triangle(tmp_path / "pins", True), 9)[2].omega
    b = modes(pinned_triangle(tmp_path / "rbe2", False), 9)[2].omega
    d = rel(a, b)
    print(f"pinned triangle against RBE2 releases: {d:.2e}")
    assert d < 5e-12
    (tmp_path / "plain").mkdir()
    text = (tmp_path / "pins" / "b.bdf").read_text()
    assert "\n,456,6\n" in text
    text = text.replace("\n,456,6\n", "\n")
    (tmp_path / "plain" / "b.bdf").write_text(text)
    c = modes(clamped_deck_scenario(tmp_path / "plain"), 9)[2].omega
    print(f"the same triangle without pins: {rel(c, b):.2e}")
    assert rel(c, b) > 0.01


# ---------------------------------------------------------------------------------------------
# CBUSH springs


def test_cbush_between_distinct_grids_closed_form(tmp_path):
    """A rigid body (CONM2: m, inertia diag(Ixx, Iyy, Izz) at GRID 2, L from the clamped GRID
    1) held by one CBUSH, its x axis from GA to GB, the orientation vector along basic z (so
    the element y is basic z and the element z is -y), the bush at S = 0.25. Each grid
    reaches the bush by a rigid link (QRG, CBUSH, Remark 11), so with the lever a = (1 - S) L
    from the bush to GRID 2 the relative motion in element axes is (u, v - a theta_z, w + a
    theta_y, theta_x, theta_y, theta_z) of the body's element-axis motion, and the
    frequencies are sqrt(K1 / m), sqrt(K4 / Ixx), and those of the 2 x 2 pencils
    [[K2, -a K2], [-a K2, a^2 K2 + K6]] with diag(m, Iz_elem) and [[K3, a K3], [a K3, a^2 K3 +
    K5]] with diag(m, Iy_elem), where the element's z is basic -y (I = Iyy) and its y basic
    z (I = Izz). Bound 1e-13: six DOFs, round-off only (7e-15 seen)."""
    L, S, m = 0.4, 0.25, 2.0
    Ixx, Iyy, Izz = 0.01, 0.02, 0.05
    K = [1.0e6, 2.0e5, 3.0e5, 400.0, 500.0, 600.0]
    cards = [card("GRID", 1, None, 0.0, 0.0, 0.0), card("GRID", 2, None, L, 0.0, 0.0),
             card("CBUSH", 5, 7, 1, 2, 0.0, 0.0, 1.0, None, S),
             card("PBUSH", 7, "K", *K),
             card("CONM2", 9, 2, None, m, 0.0, 0.0, 0.0, None, Ixx, 0.0, Iyy, 0.0, 0.0, Izz)]
    write_deck(tmp_path / "b.bdf", cards)
    st, asm, md = modes(clamped_deck_scenario(tmp_path), 6)
    a = (1 - S) * L
    closed = [math.sqrt(K[0] / m), math.sqrt(K[3] / Ixx)]
    for kt, kr, sgn, inertia in ((K[1], K[5], -1.0, Iyy), (K[2], K[4], 1.0, Izz)):
        Kp = np.array([[kt, sgn * a * kt], [sgn * a * kt, a * a * kt + kr]])
        closed += list(np.sqrt(sla.eigh(Kp, np.diag([m, inertia]), eigvals_only=True)))
    d = rel(md.omega, sorted(closed))
    print(f"CBUSH between distinct grids against its closed form: {d:.2e}")
    assert d < 1e-13


def test_cbush_in_its_cid_system_closed_form(tmp_path):
    """A CBUSH between coincident grids (CID required, QRG CBUSH Remark 6) in a CORD2R turned
    30 degrees about z and 20 about x, holding a CONM2 whose inertia is diagonal in that
    same system: each spring then moves one DOF of the body, omega = sqrt(K1..3 / m) and
    sqrt(K4..6 / I1..3). Springs in the basic axes would couple them. Bound 5e-15 (3e-16
    seen)."""
    m, I = 1.5, (0.01, 0.03, 0.07)
    K = [1.0e5, 2.0e5, 4.0e5, 100.0, 200.0, 300.0]
    c, s_ = math.cos(math.radians(30)), math.sin(math.radians(30))
    cx, sx = math.cos(math.radians(20)), math.sin(math.radians(20))
    Rz = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    R = Rz @ Rx
    z_pt, x_pt = R[:, 2], R[:, 0]
    cards = [card("GRID", 1, None, 0.0, 0.0, 0.0), card("GRID", 2, None, 0.0, 0.0, 0.0),
             card("CORD2R", 3, None, 0.0, 0.0, 0.0, *z_pt, *x_pt),
             card("CBUSH", 5, 7, 1, 2, None, None, None, 3), card("PBUSH", 7, "K", *K),
             card("CONM2", 9, 2, 3, m, 0.0, 0.0, 0.0, None, I[0], 0.0, I[1], 0.0, 0.0, I[2])]
    write_deck(tmp_path / "b.bdf", cards)
    st, asm, md = modes(clamped_deck_scenario(tmp_path), 6)
    closed = sorted([math.sqrt(k / m) for k in K[:3]]
                    + [math.sqrt(k / i) for k, i in zip(K[3:], I)])
    d = rel(md.omega, closed)
    print(f"CBUSH in its CID system against its closed form: {d:.2e}")
    assert d < 5e-15
