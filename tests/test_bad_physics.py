"""Physics the inputs must satisfy, sizes past a limit, and URDF names that are no names.

* A ``matrices`` body (``modal_db.matrix_checks``): K positive semidefinite with the six
  rigid-body motions of its nodes as its null space, M positive definite where it has mass,
  real values. The shipped panel (``scenarios/matrices``, a truss on a hub) held at its hub,
  each case one edit of its files: refused in one line naming the file and what was
  expected, exit status 2, nothing written.
* Sizes (``[files] max_mb``, ``max_cards``): a file past the limit is refused from its size
  on disk before it is read (sparse files of 1.1 GB, which hold no data, prove that nothing
  was read: reading one would take seconds and fail otherwise), and the limits can be
  raised.
* URDF link and joint names go through the scenario's own name check.
* A valid body is unchanged by the checks: bitwise the same modes with them as without, and
  a body with massless rows gives the modes of its statically condensed matrices (computed
  here with numpy from the files), with a note.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from conftest import SCENARIOS

from modal_db import matrix_checks
from modal_db.assembly import assemble
from modal_db.cli import main as modal_db
from modal_db.modes import system_modes
from modal_db.scenario import load_scenario, scenario_notes
from modal_db.structure import build_structure

FILES = SCENARIOS / "matrices"
PANEL = """
[base]
type = "clamped"

[bodies.panel]
type = "matrices"
stiffness = "matrices/panel_k.mtx"
mass = "matrices/panel_m.mtx"
nodes = "matrices/panel_nodes.csv"
dof_map = "matrices/panel_dofs.csv"
root_node = 1
units = "SI"

[joints.root]
type = "fixed"
parent = "base"
child = "panel"
"""
K0 = scipy.io.mmread(FILES / "panel_k.mtx").toarray()
M0 = scipy.io.mmread(FILES / "panel_m.mtx").toarray()
ROWS = np.loadtxt(FILES / "panel_dofs.csv", delimiter=",", dtype=int)
HELD = ROWS[:, 0] != 1  # the rows of every node but the hub (the root)


def write_mm(path: Path, A: np.ndarray, symmetry: str = "symmetric") -> None:
    scipy.io.mmwrite(path, sp.coo_matrix(A), symmetry=symmetry, precision=17)


def rows_of(node: int) -> np.ndarray:
    return np.flatnonzero(ROWS[:, 0] == node)


def first_clamped_mode() -> np.ndarray:
    """The lowest mode of K with the hub held, zero on the hub's rows."""
    _, V = sla.eigh(K0[np.ix_(HELD, HELD)], M0[np.ix_(HELD, HELD)], subset_by_index=[0, 0])
    v = np.zeros(len(ROWS))
    v[HELD] = V[:, 0]
    return v


def mechanism(K: np.ndarray) -> np.ndarray:
    """K with its lowest clamped mode v made a motion without strain: K - (K v)(K v)^T /
    (v^T K v), positive semidefinite, still free of strain in the rigid motions (K R = 0
    gives (K v)^T R = 0), and K' v = 0: a seventh null vector."""
    v = first_clamped_mode()
    Kv = K @ v
    return K - np.outer(Kv, Kv) / (v @ Kv)


def couple(A: np.ndarray, i: int, j: int, factor: float) -> np.ndarray:
    """A with A_ij = A_ji = factor sqrt(A_ii A_jj): indefinite for factor > 1."""
    A = A.copy()
    A[i, j] = A[j, i] = factor * np.sqrt(A[i, i] * A[j, j])
    return A


def rank_one_block(M: np.ndarray, node: int) -> np.ndarray:
    """M with a node's 3 x 3 translational mass m I made m (1 1 1)(1 1 1)^T / 3: the same
    diagonal, rank 1 (mass along one direction only)."""
    M = M.copy()
    r = rows_of(node)
    m = M[r[0], r[0]]
    M[np.ix_(r, r)] = m / 3.0
    return M


def pattern_file(path: Path, A: np.ndarray) -> None:
    i, j = np.nonzero(np.tril(A))
    path.write_text("%%MatrixMarket matrix coordinate pattern symmetric\n"
                    f"{A.shape[0]} {A.shape[1]} {len(i)}\n"
                    + "".join(f"{a + 1} {b + 1}\n" for a, b in zip(i, j)))


def shifted(sigma_factor: float) -> np.ndarray:
    """K - sigma M, sigma a multiple of the first clamped eigenvalue: indefinite with the
    hub held when the factor is above 1, though its diagonal stays positive."""
    lam = sla.eigh(K0[np.ix_(HELD, HELD)], M0[np.ix_(HELD, HELD)], eigvals_only=True,
                   subset_by_index=[0, 0])[0]
    return K0 - sigma_factor * lam * M0


def moved_node(folder: Path) -> None:
    """One panel node's coordinates moved by 1 cm (the panel is 0.9 m across): the table
    no longer that of the matrix."""
    f = folder / "panel_nodes.csv"
    lines = f.read_text().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.split(",")[0].strip() == "5")
    fields = [x.strip() for x in lines[k].split(",")]
    fields[2] = repr(float(fields[2]) + 0.01)
    lines[k] = ", ".join(fields) + "\n"
    f.write_text("".join(lines))


def without_stiffness(node: int) -> np.ndarray:
    """K with a node's rows and columns zero (its mass kept)."""
    K = K0.copy()
    K[rows_of(node), :] = 0.0
    K[:, rows_of(node)] = 0.0
    return K


def hollow(A: np.ndarray, i: int) -> np.ndarray:
    """A with its i-th diagonal entry zero, the rest of row i kept."""
    A = A.copy()
    A[i, i] = 0.0
    return A


def negative_count(sigma_factor: float) -> int:
    """Eigenvalues of K - sigma M with the hub held below zero, by LAPACK: the count the
    refusal must give."""
    A = shifted(sigma_factor)[np.ix_(HELD, HELD)]
    return int(np.count_nonzero(np.linalg.eigvalsh(A) < 0))


def op4_complex(folder: Path) -> None:
    import logging

    from pyNastran.op4.op4 import OP4
    log = logging.getLogger("test_bad_physics.op4")
    log.addHandler(logging.NullHandler())
    log.propagate = False
    OP4(log=log).write_op4(str(folder / "matrices" / "panel.op4"),
                           {"KAA": (6, K0 * (1 + 1e-3j)), "MAA": (6, M0)}, is_binary=False)


K_FILE, M_FILE = "panel_k.mtx", "panel_m.mtx"
SEMIDEFINITE = "expected a positive semidefinite stiffness"
MASS_PD = "expected a mass positive definite on the DOFs that have mass"
# (id, edit(folder) -> scenario text edit or None, file named, what the line must hold)
CASES = [
    ("negative definite K", lambda d: write_mm(d / K_FILE, -K0), K_FILE,
     SEMIDEFINITE + " (every diagonal entry >= 0)"),
    ("indefinite K, diagonal positive", lambda d: write_mm(d / K_FILE, couple(K0, 6, 9, 3.0)),
     K_FILE, "negative eigenvalue"),
    ("K - 1.5 lambda_1 M", lambda d: write_mm(d / K_FILE, shifted(1.5)), K_FILE,
     f"got '{negative_count(1.5)} negative eigenvalue(s)'"),
    ("K - 30 lambda_1 M", lambda d: write_mm(d / K_FILE, shifted(30.0)), K_FILE,
     f"got '{negative_count(30.0)} negative eigenvalue(s)'"),
    ("K of a mechanism", lambda d: write_mm(d / K_FILE, mechanism(K0)), K_FILE,
     "expected only the 6 rigid-body motions free of strain (with the root node held, no "
     "mechanism; or a body softer than 1e-14: bodies.panel.mechanism_tol below it), got "
     "'1 more'"),
    ("a node with mass and no stiffness", lambda d: write_mm(d / K_FILE, without_stiffness(7)),
     K_FILE, "node 7, component 1): expected stiffness on every DOF that has mass"),
    ("zero diagonal, off-diagonal entries", lambda d: write_mm(d / K_FILE, hollow(K0, 6)),
     K_FILE, "row 7 (node 2, component 1): expected a positive semidefinite stiffness (a "
     "zero diagonal only on a zero row), got 'a zero diagonal, other "
     "entries'"),
    ("M: zero diagonal, off-diagonal entries", lambda d: write_mm(
        d / M_FILE, hollow(couple(M0, 6, 7, 0.5), 6)), M_FILE, "row 7 (node 2, component 1)"),
    ("a spring to ground", lambda d: write_mm(d / K_FILE, K0 + 1e3 * np.eye(len(ROWS))
                                              * (np.arange(len(ROWS)) == 8)), K_FILE,
     "expected rigid-body motions free of strain (|K r| <= 1e-08 |K| |r|: nothing "
     "grounded, the nodes as in K), got '2.3e-06, translation along z'"),
    ("the hub clamped in the file (a penalty)",
     lambda d: write_mm(d / K_FILE, K0 + 1e12 * np.diag(~HELD)), K_FILE,
     "rigid-body motions free of strain"),
    ("a node moved 1 cm", moved_node, K_FILE, "rigid-body motions"),
    ("non-symmetric K", lambda d: write_mm(d / K_FILE, K0 + 1e-3 * np.abs(K0).max()
                                           * np.eye(len(ROWS), k=1), "general"),
     K_FILE, "expected a symmetric matrix"),
    ("all-zero M", lambda d: write_mm(d / M_FILE, 0 * M0, "general"), M_FILE,
     "expected a mass matrix with mass, got 'all zeros'"),
    ("negative M", lambda d: write_mm(d / M_FILE, -M0), M_FILE,
     MASS_PD + " (every diagonal entry >= 0)"),
    ("indefinite M, diagonal positive", lambda d: write_mm(d / M_FILE, couple(M0, 6, 7, 2.0)),
     M_FILE, "1 negative eigenvalue(s)"),
    ("singular M (a rank-1 node mass)", lambda d: write_mm(d / M_FILE, rank_one_block(M0, 7)),
     M_FILE, "a singular one (2 zero eigenvalue(s))"),
    ("M given as K", lambda d: write_mm(d / M_FILE, K0), M_FILE, "a singular one"),
    ("non-symmetric M", lambda d: write_mm(d / M_FILE, M0 + 1e-3 * np.eye(len(ROWS), k=2),
                                           "general"), M_FILE, "expected a symmetric matrix"),
    ("pattern-only K", lambda d: pattern_file(d / K_FILE, K0), K_FILE,
     "expected a real matrix (Matrix Market field 'real' or 'integer'), got \"'pattern'"),
    ("pattern-only M", lambda d: pattern_file(d / M_FILE, M0), M_FILE, "'pattern'"),
    ("complex M", lambda d: write_mm(d / M_FILE, M0 * (1 + 1e-3j)), M_FILE,
     "expected a real matrix"),
    ("a header of 10^9 rows", lambda d: (d / K_FILE).write_text(
        "%%MatrixMarket matrix coordinate real general\n1000000000 1000000000 1\n1 1 1.0\n"),
     K_FILE, "expected a square matrix of 144 rows, one per line of panel_dofs.csv, got "
     "'1000000000 x 1000000000'"),
]


@pytest.fixture
def panel(tmp_path) -> Path:
    """The shipped panel's files and a scenario holding it at its hub, in ``tmp_path``."""
    shutil.copytree(FILES, tmp_path / "matrices")
    (tmp_path / "matrices" / "make_panel.py").unlink()
    path = tmp_path / "panel.toml"
    path.write_text(PANEL)
    return path


def refused(capsys, path: Path, file: str, want: str) -> str:
    """``modal-db modes`` on ``path``: exit 2, one line naming ``file`` and holding
    ``want``, no traceback, nothing written into the scenario's folder (nor below it)."""
    before = sorted(str(p) for p in path.parent.rglob("*"))
    status = modal_db(["modes", str(path)])
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert status == 2, out.err
    assert len(lines) == 1 and len(lines[0]) <= 300 and out.out == "", out
    assert "Traceback" not in out.err and file in lines[0] and want in lines[0], lines[0]
    assert sorted(str(p) for p in path.parent.rglob("*")) == before
    return lines[0]


@pytest.mark.parametrize("edit,file,want", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_matrices_that_are_no_body_are_refused(panel, capsys, edit, file, want):
    edit(panel.parent / "matrices")
    print(refused(capsys, panel, file, want))


def test_complex_op4_is_refused(panel, capsys):
    pytest.importorskip("pyNastran")
    op4_complex(panel.parent)
    panel.write_text(PANEL.replace('"matrices/panel_k.mtx"', '"matrices/panel.op4"\n'
                                   'stiffness_matrix = "KAA"')
                     .replace('"matrices/panel_m.mtx"', '"matrices/panel.op4"\n'
                              'mass_matrix = "MAA"'))
    refused(capsys, panel, "panel.op4", "expected a real matrix, got 'a complex one'")


def scaled_eigenvalues(K: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Eigenvalues of K on the ``held`` rows scaled by its diagonal, by LAPACK."""
    A = K[np.ix_(held, held)]
    s = 1.0 / np.sqrt(np.diag(A))
    return np.linalg.eigvalsh(A * s[:, None] * s[None, :])


def test_the_two_sides_of_the_stiffness_tolerance(tmp_path):
    """STIFFNESS_TOL (1e-14 of the unit diagonal) between what a mechanism leaves and what a
    slender body has: the mechanism of the family above has a scaled eigenvalue at
    round-off (below 1e-15; 3e-16 seen), the panel's smallest is 2e-4, and a beam of 1,000
    elements in one line (the arm's link2, exported as in test_matrices) has 5e-13, which
    the check accepts."""
    from test_matrices import export_body, replace_body

    assert abs(scaled_eigenvalues(mechanism(K0), HELD)[0]) < 1e-15
    assert scaled_eigenvalues(K0, HELD)[0] > 1e-4
    src = (SCENARIOS / "arm_3d_slew.toml").read_text()
    i = src.index("elements =", src.index("[bodies.link2]"))
    long = tmp_path / "a.toml"
    long.write_text(src[:i] + "elements = 1000" + src[src.index("\n", i):])
    table = export_body(long, "link2", tmp_path)
    (tmp_path / "b.toml").write_text(replace_body(long.read_text(), "link2", table))
    spec = next(b for b in load_scenario(tmp_path / "b.toml").bodies if b.name == "link2")
    A = spec.K[spec.dofs >= 6][:, spec.dofs >= 6]
    S = sp.diags(1.0 / np.sqrt(A.diagonal()))
    lam = float(spla.eigsh((S @ A @ S).tocsc(), k=1, sigma=0.0, which="LM",
                           return_eigenvectors=False)[0])  # ARPACK, shift-invert about 0
    print(f"1,000 elements in a line: smallest scaled eigenvalue {lam:.2e}")
    assert matrix_checks.STIFFNESS_TOL < lam < 1e-12


def soft(delta: float) -> np.ndarray:
    """K with its lowest clamped eigenvalue lambda_1 made delta lambda_1, the rest of its
    spectrum unchanged: K - (1 - delta)(K v)(K v)^T / (v^T K v) (v, its mode, M-orthogonal
    to the others, so K w is unchanged for them); delta = 0 is :func:`mechanism`."""
    v = first_clamped_mode()
    Kv = K0 @ v
    return K0 - (1.0 - delta) * np.outer(Kv, Kv) / (v @ Kv)


def test_a_body_softer_than_the_shift_passes_with_a_smaller_mechanism_tol(panel, capsys):
    """A body is not a mechanism for being soft: the panel made soft in one mode, to a
    scaled eigenvalue of 3e-15 (between a mechanism's round-off, below 1e-15 here, and the
    default shift 1e-14, as a line of some 3,600 beam elements), is refused by default,
    the line naming the field that relaxes it, and accepted with ``mechanism_tol = 1e-15``;
    a bad value of the field is refused in its own line."""
    lam = scaled_eigenvalues(K0, HELD)[0]
    K = soft(3e-15 / lam)
    got = scaled_eigenvalues(K, HELD)[0]
    assert 2e-15 < got < 4e-15  # LAPACK: the softened eigenvalue where it was put
    write_mm(panel.parent / "matrices" / K_FILE, K)
    refused(capsys, panel, K_FILE, "or a body softer than 1e-14: bodies.panel.mechanism_tol "
            "below it), got '1 more'")
    panel.write_text(PANEL.replace('units = "SI"', 'units = "SI"\nmechanism_tol = 1e-15'))
    assert modal_db(["modes", str(panel)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    # Its modes: the softened one at sqrt(delta) omega_1, the next one unchanged (the
    # construction's closed form; omega_1, omega_2 by LAPACK). 3 %: the softened eigenvalue
    # is 10 times K's round-off (2e-16 of a row sum of about 4, scaled), which moves it by
    # up to some 10 % and its frequency by half that (Weyl); 1.4 % seen. The next mode
    # keeps the solver's accuracy (1.3e-12 seen).
    modes, _ = panel_modes(panel.parent)
    w = np.sqrt(sla.eigh(K0[np.ix_(HELD, HELD)], M0[np.ix_(HELD, HELD)], eigvals_only=True,
                         subset_by_index=[0, 1]))
    assert modes.omega[0] == pytest.approx(np.sqrt(3e-15 / lam) * w[0], rel=0.03)
    assert modes.omega[1] == pytest.approx(w[1], rel=1e-10)
    for bad in ("0.0", "-1e-15", "1e-3", '"small"'):
        panel.write_text(PANEL.replace('units = "SI"', f'units = "SI"\nmechanism_tol = {bad}'))
        refused(capsys, panel, "panel.toml", "bodies.panel.mechanism_tol")


@pytest.mark.parametrize("values,digits", [
    (np.array([1.0, -2.0, 300.0, 0.0]), 1),
    (np.array([1.25, -0.5, 1e-7]), 3),
    (np.array([float(f"{x:.9e}") for x in np.linspace(0.1, 7.3, 50)]), 10),
    (np.array([float(f"{x:.11e}") for x in np.geomspace(1e-9, 1e9, 50)]), 12),
    (np.linspace(0.1, 7.3, 50), None),  # doubles at full precision: beyond 12 digits
])
def test_significant_digits_are_those_the_values_were_written_with(values, digits):
    assert matrix_checks.significant_digits(values) == digits


def test_a_mechanism_rounded_to_ten_digits_is_accepted_with_a_note(panel, capsys):
    """Written with 10 significant digits, the panel's mechanism leaves a scaled eigenvalue
    near 1e-10, above any shift that would pass slender bodies: accepted (its rigid motions
    are within RIGID_TOL), with a note that says the rounding's reach (5e-10 times the
    largest row sum of |K_ff| scaled by its diagonal, Weyl's bound, computed here with
    numpy) holds one eigenvalue. The valid panel at 10 digits gets no note (its smallest,
    2e-4, is far out of reach), nor at 17."""
    scipy.io.mmwrite(panel.parent / "matrices" / K_FILE, sp.coo_matrix(mechanism(K0)),
                     symmetry="symmetric", precision=10)
    A = scipy.io.mmread(panel.parent / "matrices" / K_FILE).toarray()[np.ix_(HELD, HELD)]
    s = 1.0 / np.sqrt(np.diag(A))
    reach = 5e-10 * np.abs(A * s[:, None] * s[None, :]).sum(axis=1).max()
    assert np.count_nonzero(np.abs(np.linalg.eigvalsh(A * s[:, None] * s[None, :])) < reach) == 1
    scen = load_scenario(panel)
    notes = [n for n in scenario_notes(scen) if "rounding" in n]
    assert notes == [f"bodies.panel: {K_FILE}: 1 eigenvalue(s) of the stiffness with the root "
                     f"held (scaled by its diagonal) within {reach:.1g} of zero, the reach of "
                     "its 10-digit entries' rounding: a mechanism there would pass as a mode "
                     "near 0 Hz (write the matrices with 17 digits to tell)"], notes
    for precision in (10, 17):
        scipy.io.mmwrite(panel.parent / "matrices" / K_FILE, sp.coo_matrix(K0),
                         symmetry="symmetric", precision=precision)
        assert not load_scenario(panel).bodies[0].notes


# ---------------------------------------------------------------------------------------------
# Size limits

def sparse_file(path: Path, size: float = 1.1e9) -> None:
    """A file of ``size`` bytes that holds no data blocks (a hole): stat says 1.1 GB."""
    with open(path, "wb") as f:
        f.truncate(int(size))


@pytest.mark.parametrize("key,name", [("stiffness", "panel_k.mtx"), ("mass", "panel_m.mtx"),
                                      ("nodes", "panel_nodes.csv"),
                                      ("dof_map", "panel_dofs.csv")])
def test_a_matrices_file_past_the_default_size_is_refused_unread(panel, capsys, key, name):
    sparse_file(panel.parent / "matrices" / name)
    line = refused(capsys, panel, f"bodies.panel.{key}", "expected at most 1,000 MB to read "
                   f"([files] max_mb raises the limit), got '1,100.0 MB ({name})'")
    assert "panel.toml" in line


def test_the_size_limit_is_raised_by_files_max_mb(panel, capsys):
    panel.write_text(PANEL + "\n[files]\nmax_mb = 0.01\n")
    refused(capsys, panel, "bodies.panel.stiffness", "at most 0.01 MB")
    panel.write_text(PANEL + "\n[files]\nmax_mb = 1\n")
    assert modal_db(["modes", str(panel)]) == 0, capsys.readouterr().err


@pytest.mark.parametrize("value", ["0", "-1.0", '"big"'])
def test_a_bad_max_mb_is_refused(panel, capsys, value):
    panel.write_text(PANEL + f"\n[files]\nmax_mb = {value}\n")
    refused(capsys, panel, "files.max_mb", "expected a positive number (MB)")


@pytest.fixture
def boom(tmp_path) -> Path:
    pytest.importorskip("pyNastran")
    shutil.copytree(SCENARIOS / "nastran", tmp_path / "nastran")
    path = tmp_path / "boom.toml"
    path.write_text((SCENARIOS / "nastran_boom_unfold.toml").read_text())
    return path


def test_a_deck_past_the_default_size_is_refused_unread(boom, capsys):
    sparse_file(boom.parent / "nastran" / "boom.bdf")
    refused(capsys, boom, "bodies.boom.file", "got '1,100.0 MB (boom.bdf)'")


def test_an_include_past_the_size_limit_is_refused_before_it_is_read(boom, capsys):
    """The deck (2,905 bytes) fits in 3,000 bytes, its INCLUDE (625 bytes) does not."""
    boom.write_text(boom.read_text() + "\n[files]\nmax_mb = 0.003\n")
    line = refused(capsys, boom, "boom.bdf", "INCLUDE boom_properties.bdf: expected a deck "
                   "of at most 0.003 MB with its INCLUDEs ([files] max_mb raises the limit), "
                   "got '3,530 bytes'")
    assert (boom.parent / "nastran" / "boom.bdf").stat().st_size == 2905, line


def test_a_deck_of_too_many_cards_is_refused_before_parsing(boom, capsys):
    """200,001 GRIDs (the default limit is 200,000 cards): refused after the text is read
    (about 5 MB) and before pyNastran parses it (some 16 s for that many cards)."""
    deck = boom.parent / "nastran" / "boom.bdf"
    text = deck.read_text()
    k = text.index("BEGIN BULK\n") + len("BEGIN BULK\n")
    deck.write_text(text[:k] + "".join(f"GRID,{1000 + i},,0.,0.,{i}.\n"
                                       for i in range(200_001)) + text[k:])
    print(refused(capsys, boom, "bodies.boom.file", "expected a deck of at most 200,000 cards"))


def test_max_cards_lowers_and_raises_the_card_limit(boom, capsys):
    text = boom.read_text()
    boom.write_text(text + "\n[files]\nmax_cards = 10\n")
    refused(capsys, boom, "bodies.boom.file", "expected a deck of at most 10 cards, its "
            "INCLUDEs counted ([files] max_cards raises the limit)")
    boom.write_text(text + "\n[files]\nmax_cards = 1000\n")
    assert modal_db(["modes", str(boom)]) == 0, capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# URDF names

URDF_NAMES = ["a/b", "..", ".", "", "a\\b", "tab&#9;here", "new&#10;line"]
URDF_CASES = ([(f"link {n!r}", "link", n) for n in URDF_NAMES]
              + [(f"joint {n!r}", "joint", n) for n in URDF_NAMES[:4]])


@pytest.mark.parametrize("tag,name", [c[1:] for c in URDF_CASES],
                         ids=[c[0] for c in URDF_CASES])
def test_a_urdf_name_that_is_no_name_is_refused(tmp_path, capfd, tag, name):
    """The payload link (and its references), or the elbow joint, renamed."""
    shutil.copy(SCENARIOS / "urdf_flexible_arm.toml", tmp_path / "arm.toml")
    (tmp_path / "urdf").mkdir()
    text = (SCENARIOS / "urdf" / "flexible_arm.urdf").read_text()
    if tag == "link":
        text = text.replace('"payload"', f'"{name}"')
    else:
        text = text.replace('name="elbow"', f'name="{name}"')
    (tmp_path / "urdf" / "flexible_arm.urdf").write_text(text)
    scen = tmp_path / "arm.toml"
    before = sorted(p.name for p in tmp_path.iterdir())
    status = modal_db(["modes", str(scen)])
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and len(lines[0]) <= 300 and "Traceback" not in err, err
    assert "arm.toml" in lines[0] and f"tree.urdf ({tag} name): expected names" in lines[0]
    assert "\t" not in lines[0] and sorted(p.name for p in tmp_path.iterdir()) == before


# ---------------------------------------------------------------------------------------------
# A valid body is unchanged

def panel_modes(folder: Path):
    """The panel of ``folder/panel.toml`` held at its hub: its 8 lowest modes and the
    scenario."""
    scen = load_scenario(folder / "panel.toml")
    st = build_structure(scen)
    return system_modes(assemble(st, st.scenario.q0), 8), scen


def test_checks_leave_a_valid_body_bitwise_unchanged(panel, monkeypatch):
    """The shipped panel's modes with the checks and with them replaced by no-ops: the same
    bits (the checks read K and M and change nothing); the spec's K and M are the files'."""
    with_checks, scen = panel_modes(panel.parent)
    spec = scen.bodies[0]
    assert np.array_equal(spec.K.toarray(), K0) and np.array_equal(spec.M.toarray(), M0)
    assert not spec.notes
    import modal_db.matrices as matrices
    monkeypatch.setattr(matrices, "check_stiffness", lambda *a: None)
    monkeypatch.setattr(matrices, "check_mass", lambda *a: 0)
    without, _ = panel_modes(panel.parent)
    assert np.array_equal(with_checks.omega, without.omega)
    assert np.array_equal(with_checks.shapes, without.shapes)


def test_massless_rows_are_condensed_with_a_note(panel):
    """Node 7's mass rows zeroed: accepted, one note, and the modes those of the files' K
    and M with the hub held and node 7's translations condensed statically (Guyan, AIAA J.
    3(2), 1965: K_rr - K_rc K_cc^-1 K_cr, M_rr), by scipy.linalg.eigh here. Bound 1e-11:
    the same matrices, one condensation apart (as test_matrices' panel, 2e-12)."""
    c = rows_of(7)
    M = M0.copy()
    M[c, :] = 0.0
    M[:, c] = 0.0
    write_mm(panel.parent / "matrices" / M_FILE, M)
    modes, scen = panel_modes(panel.parent)
    notes = [n for n in scenario_notes(scen) if "without mass" in n]
    assert notes == ["bodies.panel: 3 row(s) of panel_m.mtx without mass, condensed "
                     "statically where no joint holds them (exact for the modes; rows without "
                     "stiffness either are left out)"], scenario_notes(scen)
    keep = np.flatnonzero(HELD & ~np.isin(np.arange(len(ROWS)), c))
    Kred = K0[np.ix_(keep, keep)] - K0[np.ix_(keep, c)] @ np.linalg.solve(
        K0[np.ix_(c, c)], K0[np.ix_(c, keep)])
    ref = np.sqrt(sla.eigh(Kred, M[np.ix_(keep, keep)], eigvals_only=True,
                           subset_by_index=[0, 7]))
    d = float(np.max(np.abs(modes.omega / ref - 1)))
    print(f"panel with node 7 massless against its condensed files: {d:.2e}")
    assert d < 1e-11


def lumped_beam(tmp_path: Path) -> tuple[Path, np.ndarray, int]:
    """The arm's link2 (8 elements) exported as in test_matrices, its mass replaced by a
    lumped one with rotary inertia about x only (a lumped beam's torsional inertia): the
    scenario, the mass matrix and its row count."""
    from test_matrices import scenario_with_matrices

    _, new = scenario_with_matrices(tmp_path, "arm_3d_slew.toml", "link2")
    lines = (tmp_path / "link2_dofs.txt").read_text().splitlines()
    m = sum(1 for ln in lines if ln and not ln.startswith("#"))
    comp = np.arange(m) % 6  # six rows a node, in component order
    M = np.diag(np.where(comp < 3, 0.1, np.where(comp == 3, 1e-4, 0.0)))
    return new, M, m


def test_a_rotary_inertia_about_one_axis_counts_along_it(tmp_path, capsys):
    """Every node's rotary inertia about x only: M singular on each rotation triple but
    positive definite along x, as the condensation keeps it; accepted (exit 0), and the
    rows without mass (y, z rotations of the 9 nodes) are the note's."""
    scen, M, _ = lumped_beam(tmp_path)
    write_mm(tmp_path / "link2_m.mtx", M)
    status = modal_db(["modes", str(scen)])
    out = capsys.readouterr()
    assert status == 0, out.err
    assert "note: bodies.link2: 18 row(s) of link2_m.mtx without mass" in out.out


def test_a_singular_rotary_inertia_coupled_along_its_null_axis_is_refused(tmp_path, capsys):
    """Node 3's rotary inertia J/2 [[1, 1], [1, 1]] in x, y (singular about (1, -1)) with
    that axis coupled to its x translation: indefinite (d^T M d = 0 while M d != 0)."""
    scen, M, _ = lumped_beam(tmp_path)
    r = 12 + np.arange(6)  # node 3's rows
    M[np.ix_(r[3:5], r[3:5])] = 0.5e-4
    M[r[3], r[0]] = M[r[0], r[3]] = 1e-3
    M[r[4], r[0]] = M[r[0], r[4]] = -1e-3
    write_mm(tmp_path / "link2_m.mtx", M)
    refused(capsys, scen, "link2_m.mtx", MASS_PD + " (no mass coupled along the null axis "
            "of a singular rotary inertia), got '0.00141'")
