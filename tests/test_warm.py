"""Warm-started chains (modal_db.warm) against independent cold solves.

The reference is LAPACK's dense ``eigh`` of the same pencil (432 DOF), a separate method from
the chain's (start space, Rayleigh-Ritz, Krylov blocks on a sparse factorization) and from the
package's cold solver (ARPACK). The chain accepts a pair at a normwise backward error of 1e-8;
Rayleigh quotients make the eigenvalue error quadratic in the vector error, so frequencies
agree far below that (1e-7 relative is a loose bound), and shapes to a MAC of 1 - 1e-6.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENARIOS, structure_of

from modal_db.assembly import assemble, body_axes
from modal_db.reduced import body_frame_shapes
from modal_db.structure import build_structure
from modal_db.warm import OVERSAMPLE, ChainLink, chain_step, warm_eigen_pairs


def lattice(bays: int) -> dict:
    t = {"type": "lattice", "bays": bays, "bay_length": 0.5, "width": 0.5,
         "elements_per_member": 1, "area": 8.718e-5, "iy": 3.599e-9, "iz": 3.599e-9,
         "torsion_constant": 7.198e-9, "youngs_modulus": 70.0e9, "poisson_ratio": 0.33,
         "density": 2700.0, "theory": "euler-bernoulli"}
    return t


@pytest.fixture(scope="module")
def boom_arm():
    """A 6 m lattice boom with a 3 m lattice arm on a revolute joint at its tip (432 DOF):
    the benchmark's structure at a size a test affords."""
    return structure_of({
        "base": {"type": "clamped", "planar": False},
        "bodies": {"boom": lattice(12), "arm": lattice(6)},
        "joints": {"root": {"type": "fixed", "parent": "base", "child": "boom"},
                   "deploy": {"type": "revolute", "parent": "boom", "child": "arm",
                              "at": [6.0, 0.25, 0.25], "axis": [0.0, 0.0, 1.0],
                              "angle_deg": 0.0}}})


def dense_pairs(asm, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The lowest ``count`` pairs by dense LAPACK eigh, mass-normalised."""
    import scipy.linalg as sla

    return sla.eigh(asm.K.toarray(), asm.M.toarray(), subset_by_index=[0, count - 1])


def mac(a: np.ndarray, b: np.ndarray, M) -> np.ndarray:
    """Mass-weighted MAC of matching columns."""
    num = np.einsum("ij,ij->j", a, M @ b) ** 2
    return num / (np.einsum("ij,ij->j", a, M @ a) * np.einsum("ij,ij->j", b, M @ b))


#: Modes kept in these tests: 1.8 to 52 Hz, well apart from the next ones. (Where the cut
#: falls inside a dense cluster, e.g. the members' own bending modes of a lattice meshed with
#: two elements per member, warm starts converge slowly and fall back to cold solves: correct,
#: only slower; the fallback test covers that path.)
KEEP = 8


def test_chain_matches_independent_cold_solves(boom_arm):
    keep = KEEP
    link = None
    warm = 0
    for deg in np.arange(0.0, 40.0, 4.0):
        asm = assemble(boom_arm, np.radians([deg]))
        step = chain_step(boom_arm, asm, keep, True, link)
        lam, V, res, link = step.lam, step.shapes, step.residuals, step.link
        warm += step.warm
        lam_c, V_c = dense_pairs(asm, keep)
        assert np.abs(lam / lam_c - 1).max() < 1e-7
        assert res.accepted.all()
        # Only non-degenerate modes have a unique shape to compare.
        f = np.sqrt(lam_c)
        gap = np.minimum(np.r_[np.inf, np.diff(f)], np.r_[np.diff(f), np.inf]) / f
        assert mac(V, V_c, asm.M)[gap > 1e-3].min() > 1 - 1e-6
    assert warm == 8, "every point after the second must come from an accepted warm start"


def start_residual(st, link, asm, keep) -> float:
    """Largest backward error of the Rayleigh-Ritz pairs on a link's start space alone."""
    start = link.start(body_axes(st, asm))
    return warm_eigen_pairs(asm.K, asm.M, keep, start, blocks=0,
                            width=keep + OVERSAMPLE)[2].relative[:keep].max()


def test_two_point_start_space_is_second_order_in_the_step(boom_arm):
    # The start space [Phi_k, Phi_k-1] holds the linear extrapolation of the modes, so its
    # Ritz pairs are O(h^2) off; Phi_k alone is O(h). Measured on steps h = 2, 1, 0.5 deg
    # ending at 20 deg: observed orders 2.3 and 2.0 (1.7 is the pre-asymptotic floor
    # accepted); a one-point start stays ~1e-3.
    keep = KEEP
    two, one = [], []
    for h in (2.0, 1.0, 0.5):
        asms = [assemble(boom_arm, np.radians([20.0 - k * h])) for k in (2, 1, 0)]
        link = None
        for asm in asms[:2]:
            link = chain_step(boom_arm, asm, keep, True, link).link
        two.append(start_residual(boom_arm, link, asms[2], keep))
        one.append(start_residual(boom_arm, ChainLink(link.axes, link.shapes), asms[2], keep))
    order = np.log2(np.array(two[:-1]) / np.array(two[1:]))
    assert order.min() > 1.7, order
    assert max(two[i] / one[i] for i in range(3)) < 1e-3, (two, one)


def test_bad_start_fails_and_chain_falls_back_to_cold(boom_arm):
    keep = KEEP
    asm = assemble(boom_arm, np.radians([20.0]))
    rng = np.random.default_rng(1)
    junk = rng.standard_normal((asm.n, keep + OVERSAMPLE))
    *_, status = warm_eigen_pairs(asm.K, asm.M, keep, junk, blocks=0)
    assert status == "failed"  # a random space passes no residual test
    flat = np.repeat(junk[:, :1], keep + OVERSAMPLE, axis=1)  # one direction, repeated
    *_, status = warm_eigen_pairs(asm.K, asm.M, keep, flat)
    assert status == "failed"
    G = body_axes(boom_arm, asm)
    link = ChainLink(G, junk, ChainLink(G, junk))
    step = chain_step(boom_arm, asm, keep, True, link)
    assert step.tried and not step.warm, "a warm start from junk must be tried and refused"
    lam_c = dense_pairs(asm, keep)[0]
    assert np.abs(step.lam / lam_c - 1).max() < 1e-7


def test_body_axes_agree_with_body_frame_shapes(boom_arm):
    # Two code paths: body_axes builds G from master rows; body_frame_shapes rotates full
    # nodal DOFs node by node. At master rows they must agree, and G must be orthogonal.
    asm = assemble(boom_arm, np.radians([33.0]))
    G = body_axes(boom_arm, asm)
    assert abs(G.T @ G - np.eye(asm.n)).max() < 1e-14
    V = np.random.default_rng(2).standard_normal((asm.n, 3))
    X, _ = body_frame_shapes(boom_arm, asm, V)
    rows = asm.master_rows >= 0
    assert np.abs((G.T @ V)[rows] - X[asm.master_rows[rows]]).max() < 1e-13


def test_sturm_count_equals_the_dense_spectrum(boom_arm):
    # The count of eigenvalues below sigma from the L D L^T pivots against the complete
    # dense spectrum of the same pencil (scipy.linalg.eigh, LAPACK's tridiagonal QR): exact
    # integers, at shifts inside every gap of the lowest 20 and on both sides of a
    # degenerate pair (the boom's two bending directions).
    import scipy.linalg as sla

    from modal_db.modes import count_below

    asm = assemble(boom_arm, np.radians([10.0]))
    lam = sla.eigh(asm.K.toarray(), asm.M.toarray(), eigvals_only=True)
    for i in range(20):
        if lam[i + 1] - lam[i] > 1e-6 * lam[i + 1]:
            sigma = 0.5 * (lam[i] + lam[i + 1])
            assert count_below(asm.K, asm.M, sigma) == i + 1


def test_sturm_check_catches_a_mode_missing_from_a_warm_start(boom_arm):
    # A start space of exact eigenvectors with mode 3 taken out: its Ritz pairs are exact
    # eigenpairs (modes 1, 2, 4, 5, ...), so every residual passes, and only the Sturm
    # count can tell that one below the top is missing. The chain must then refuse the
    # warm start and solve cold.
    from modal_db.modes import missed_modes

    keep = KEEP
    asm = assemble(boom_arm, np.radians([20.0]))
    lam_c, V_c = dense_pairs(asm, keep + OVERSAMPLE + 1)
    holed = np.delete(V_c, 2, axis=1)
    lam, _, res, status = warm_eigen_pairs(asm.K, asm.M, keep, holed, blocks=0)
    assert res[:keep].accepted.all(), "the holed start passes the residual test"
    assert np.isclose(lam[2], lam_c[3], rtol=1e-10)
    assert missed_modes(asm.K, asm.M, lam[:keep]) == 1
    assert status == "missed"
    full, *_ = warm_eigen_pairs(asm.K, asm.M, keep, V_c[:, :keep + OVERSAMPLE], blocks=0)
    assert missed_modes(asm.K, asm.M, full[:keep]) == 0
    # A link carries its point's shapes: the start at the same point is then the holed set
    # itself (G G^T = I).
    G = body_axes(boom_arm, asm)
    step = chain_step(boom_arm, asm, keep, True, ChainLink(G, holed, ChainLink(G, holed)))
    assert step.tried and not step.warm
    assert np.abs(step.lam / lam_c[:keep] - 1).max() < 1e-7


def normwise_backward_error(K, M, lam: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The acceptance measure before issue 11: ||K v - lam M v||_2 / ((||K||_1 + |lam|
    ||M||_1) ||v||_2), accepted at 1e-8."""
    import scipy.sparse.linalg as spla

    R = K @ V - (M @ V) * lam
    return np.linalg.norm(R, axis=0) / ((spla.norm(K, 1) + np.abs(lam) * spla.norm(M, 1))
                                        * np.linalg.norm(V, axis=0))


def test_a_corrupted_warm_pair_is_caught_and_refined(boom_arm):
    # A start space of exact eigenvectors (dense LAPACK) with mode 3 given a share 5e-6 of
    # a mode outside the space (the 22nd, 177 Hz against 8.3 Hz): its Ritz pair is then off
    # by that share. The normwise backward error the solver used to accept (<= 1e-8) lets
    # it through; the per-mode residual (5.6e-5 against the 1e-5 tolerance) does not, and
    # one Krylov block (K^-1 M damps the stray mode by (8.3 / 177)^2) repairs it.
    from modal_db.modes import RESIDUAL_TOL

    keep, p = KEEP, KEEP + OVERSAMPLE
    asm = assemble(boom_arm, np.radians([20.0]))
    lam_c, V_c = dense_pairs(asm, p + 10)
    start = V_c[:, :p].copy()
    start[:, 2] += 5e-6 * V_c[:, p + 9]
    lam, V, res, status = warm_eigen_pairs(asm.K, asm.M, keep, start, blocks=0)
    assert normwise_backward_error(asm.K, asm.M, lam[:keep], V[:, :keep]).max() < 1e-8
    assert status == "failed"
    assert np.flatnonzero(~res.accepted).tolist() == [2]
    assert res.relative[2] > 5 * RESIDUAL_TOL
    # Refined: with the default blocks, every pair passes and agrees with the dense solve
    # (eigenvalues to 1e-9, achieved 2.1e-10: the dense solve's own round-off; shapes to a
    # MAC of 1 - 1e-13, achieved 7e-16).
    lam, V, res, status = warm_eigen_pairs(asm.K, asm.M, keep, start)
    assert status == "warm" and res.accepted.all()
    assert np.abs(lam[:keep] / lam_c[:keep] - 1).max() < 1e-9
    assert mac(V[:, :keep], V_c[:, :keep], asm.M).min() > 1 - 1e-13
    # The same through a chain: tried, and warm after refinement.
    G = body_axes(boom_arm, asm)
    step = chain_step(boom_arm, asm, keep, True, ChainLink(G, start, ChainLink(G, start)))
    assert step.tried and step.warm and step.residuals.accepted.all()
    assert np.abs(step.lam / lam_c[:keep] - 1).max() < 1e-9


def test_fine_mesh_warm_starts_match_cold_solves(tmp_path):
    # Issue 11's measurement: the unfold at 512 elements per beam (3,072 DOF, ||K||_1 ~ 1e14).
    # With the acceptance test before issue 11 (the normwise backward error), its database's
    # warm-started points were up to 9.5 % off the cold solve in frequency and 5e-3 off in
    # MAC, and its slew 1.1 % of the peak off Exudyn against 0.14 % for a cold build. The
    # start space's Ritz pairs still look like that (normwise backward error < 1e-8,
    # per-mode residual > 1e-2) and must be refused; what the chain returns (refined or
    # cold) must be the cold solve's: frequencies to 1e-6 (achieved 1.5e-7 and 2.6e-7 at the
    # warm points; the chain's cold points, 12 modes, differ from the 8-mode cold solve by
    # up to 5.5e-7, this pencil's conditioning) and shapes to a MAC of 1 - 1e-12 (achieved
    # 2e-14).
    from modal_db.modes import eigen_pairs
    from modal_db.scenario import load_scenario

    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    path = tmp_path / "unfold512.toml"
    path.write_text(text.replace("elements = 8\n", "elements = 512\n"))
    st = build_structure(load_scenario(path))
    link, keep = None, 8
    for deg in (90.0, 85.0, 80.0, 75.0):
        asm = assemble(st, np.radians([deg]))
        if link is not None and link.previous is not None:
            start = link.start(body_axes(st, asm))
            lam, V, res, status = warm_eigen_pairs(asm.K, asm.M, keep, start, blocks=0,
                                                   width=keep + OVERSAMPLE)
            assert normwise_backward_error(asm.K, asm.M, lam[:keep], V[:, :keep]).max() < 1e-8
            assert status == "failed" and res.relative.max() > 1e-2
        step = chain_step(st, asm, keep, True, link)
        link = step.link
        lam_c, V_c, *_ = eigen_pairs(asm.K, asm.M, keep)
        assert np.abs(step.lam / lam_c - 1).max() < 1e-6
        assert mac(step.shapes, V_c, asm.M).min() > 1 - 1e-12
        assert step.residuals.accepted.all()
