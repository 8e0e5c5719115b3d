"""One factorization per warm point (modal_db.shifted): K - sigma M with sigma in the gap after
the checked Ritz values gives the Sturm count, the Krylov blocks and a residual norm.

References independent of that path: LAPACK's dense ``eigh`` of the same pencil (the exact
eigenpairs and the complete spectrum) and dense solves with K for the energy-norm residual
``rho = ||r||_{K^+} / ||v||_K`` whose bounds the acceptance test carries. The models are a
6 m lattice boom with a 3 m arm on a revolute joint (432 DOF, clamped, as tests/test_warm.py)
and the same boom and arm on a free base (six rigid modes).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla
from conftest import structure_of

from modal_db.assembly import assemble, body_axes
from modal_db.modes import RESIDUAL_TOL, rigid_projector
from modal_db.shifted import gap_shift, shifted_pencil
from modal_db.warm import OVERSAMPLE, ChainLink, chain_step, warm_eigen_pairs

KEEP = 8  # as tests/test_warm.py: 1.8 to 52 Hz, apart from the next modes


def lattice(bays: int) -> dict:
    return {"type": "lattice", "bays": bays, "bay_length": 0.5, "width": 0.5,
            "elements_per_member": 1, "area": 8.718e-5, "iy": 3.599e-9, "iz": 3.599e-9,
            "torsion_constant": 7.198e-9, "youngs_modulus": 70.0e9, "poisson_ratio": 0.33,
            "density": 2700.0, "theory": "euler-bernoulli"}


def boom_and_arm(base: str):
    return structure_of({
        "base": {"type": base, "planar": False},
        "bodies": {"boom": lattice(12), "arm": lattice(6)},
        "joints": {"root": {"type": "fixed", "parent": "base", "child": "boom"},
                   "deploy": {"type": "revolute", "parent": "boom", "child": "arm",
                              "at": [6.0, 0.25, 0.25], "axis": [0.0, 0.0, 1.0],
                              "angle_deg": 0.0}}})


@pytest.fixture(scope="module", params=["clamped", "free"])
def model(request):
    """(structure, assembly at 20 deg, rigid vectors or None, dense elastic pairs)."""
    st = boom_and_arm(request.param)
    asm = assemble(st, np.radians([20.0]))
    rigid = asm.rigid[:, list(asm.rigid_dirs)] if asm.free else None
    r = 0 if rigid is None else rigid.shape[1]
    lam, V = sla.eigh(asm.K.toarray(), asm.M.toarray(), subset_by_index=[0, r + 40])
    return st, asm, rigid, lam[r:], V[:, r:]


def energy_rho(asm, rigid, lam: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``||K v - lam M v||_{K^+} / ||v||_K`` per column by dense solves (K^+ the
    inertia-relief pseudo-inverse on a free base: the residual has no rigid part, so the
    minimum-norm solution of K x = r gives r^T x)."""
    R = asm.K @ V - (asm.M @ V) * lam
    X = np.linalg.lstsq(asm.K.toarray(), R, rcond=None)[0]
    return np.sqrt(np.abs(np.einsum("ij,ij->j", R, X))
                   / np.einsum("ij,ij->j", V, asm.K @ V))


def perturbed_start(asm, rigid, V_exact: np.ndarray, share: float, seed: int) -> np.ndarray:
    """The exact first KEEP + OVERSAMPLE shapes, each given a random share of the next 25
    modes and of a random vector (rigid part removed)."""
    rng = np.random.default_rng(seed)
    p = KEEP + OVERSAMPLE
    start = V_exact[:, :p] + share * V_exact[:, p:p + 25] @ rng.standard_normal((25, p))
    start += 0.1 * share * rng.standard_normal(start.shape)
    _, project = rigid_projector(asm.M.tocsr(), rigid)
    return start if project is None else project(start)


def test_shifted_residual_bounds_the_energy_norm_residual(model):
    # The theorem of modal_db.shifted: the reported residual is >= rho / 2, rho the energy-
    # norm residual whose bounds the acceptance test states. A family of starts from 1e-8
    # to 1e-3 off the exact modes (residuals 1e-7 to 0.7), on a clamped and a free model.
    # Close as well as safe where it decides (residuals up to 4e-2, four decades above the
    # tolerance): at most 1.1 rho / 2, measured 1.01 to 1.06 (1.03 to 1.15 on the
    # 21,024-DOF boom); far off (share 1e-3) the second-order factor 1 / (1 - beta) and the
    # weights 1 / (lam_j - sigma) of the modes next to the shift make it 1.1 to 2.2.
    _, asm, rigid, _, V_exact = model
    for k, share in enumerate((1e-8, 1e-6, 1e-5, 1e-4, 1e-3)):
        start = perturbed_start(asm, rigid, V_exact, share, k)
        lam, V, res, _ = warm_eigen_pairs(asm.K, asm.M, KEEP, start, rigid=rigid,
                                          reference_dofs=asm.reference_dofs, blocks=0)
        rho = energy_rho(asm, rigid, lam[:KEEP], V[:, :KEEP])
        ratio = res.relative / (rho / 2)
        assert ratio.min() >= 1.0 - 1e-9, (share, ratio)  # 1e-9: the dense solve's digits
        if share < 1e-3:
            assert ratio.max() <= 1.1, (share, ratio)
        if share == 1e-8:
            assert res.accepted.all()


def test_the_shift_sits_in_the_gap_and_counts_the_spectrum(model):
    # sigma between the KEEP-th and the next eigenvalue; its L D L^T's negative pivots are
    # the dense spectrum's eigenvalues below it (rigid modes included), an exact integer.
    _, asm, rigid, lam, _ = model
    r = 0 if rigid is None else rigid.shape[1]
    sigma = gap_shift(lam, KEEP)
    assert lam[KEEP - 1] < sigma < lam[KEEP]
    assert shifted_pencil(asm.K, asm.M, sigma).negatives == r + KEEP
    assert gap_shift(lam, len(lam)) is None  # no next value
    assert gap_shift(np.array([1.0, 1.0 + 1e-4]), 1) is None  # a near-degenerate pair


@pytest.mark.parametrize("hole", [2, KEEP])
def test_a_missed_mode_is_caught_by_the_shifted_count(model, hole):
    # Exact eigenvectors with one taken out: the Ritz pairs are exact eigenpairs, so every
    # residual passes and only the count tells. hole = 2 (the third mode, below the top:
    # the case the cold solve's Sturm check catches) and hole = KEEP (the first mode past
    # the checked ones: its eigenvalue lies below the shift, which the next Ritz value
    # places above it, so it is caught too; the cold check's shift, under the top checked
    # frequency, would not see it).
    _, asm, rigid, lam_c, V_c = model
    holed = np.delete(V_c[:, :KEEP + OVERSAMPLE + 1], hole, axis=1)
    lam, _, res, status = warm_eigen_pairs(asm.K, asm.M, KEEP, holed, rigid=rigid,
                                           reference_dofs=asm.reference_dofs, blocks=0)
    assert res.accepted.all()
    assert status == "missed"
    full, _, res, status = warm_eigen_pairs(asm.K, asm.M, KEEP, V_c[:, :KEEP + OVERSAMPLE],
                                            rigid=rigid, reference_dofs=asm.reference_dofs,
                                            blocks=0)
    assert status == "warm" and res.accepted.all()
    # Exact vectors: what is left is the dense solve's round-off (1.5e-10).
    assert np.abs(full[:KEEP] / lam_c[:KEEP] - 1).max() < 1e-9


def test_a_warm_point_factors_once_and_a_refused_one_falls_back(model, monkeypatch):
    # The point of the module: a warm start factors K - sigma M once (SuperLU's splu), where
    # the cold solve factors K and K - sigma M. A holed start (a missed mode) pays a second
    # factorization to measure its residuals in the energy norm, then the cold solve's two.
    st, asm, rigid, lam_c, V_c = model
    calls = []
    real = spla.splu
    monkeypatch.setattr(spla, "splu", lambda *a, **k: calls.append(1) or real(*a, **k))
    G = body_axes(st, asm)
    shapes = V_c[:, :KEEP + OVERSAMPLE]
    step = chain_step(st, asm, KEEP, True, ChainLink(G, shapes, ChainLink(G, shapes)))
    assert step.warm and len(calls) == 1
    assert np.abs(step.lam / lam_c[:KEEP] - 1).max() < 1e-9  # dense round-off, 1.5e-10
    calls.clear()
    step = chain_step(st, asm, KEEP, True, None)
    assert not step.tried and len(calls) == 2
    calls.clear()
    holed = np.delete(V_c[:, :KEEP + OVERSAMPLE + 1], 2, axis=1)
    step = chain_step(st, asm, KEEP, True, ChainLink(G, holed, ChainLink(G, holed)))
    assert step.tried and not step.warm and len(calls) == 4
    assert np.abs(step.lam / lam_c[:KEEP] - 1).max() < 1e-7  # the cold solve's accuracy


def test_a_corrupted_pair_is_refined_by_a_shift_invert_block(model):
    # Mode 3 of an exact start given a share 1e-4 of mode 30: its residual is refused
    # (above RESIDUAL_TOL), and one block of (K - sigma M)^-1 M repairs it to the dense
    # solution (eigenvalues to 1e-9, the dense solve's round-off).
    _, asm, rigid, lam_c, V_c = model
    start = V_c[:, :KEEP + OVERSAMPLE].copy()
    start[:, 2] += 1e-4 * V_c[:, 30]
    *_, res, status = warm_eigen_pairs(asm.K, asm.M, KEEP, start, rigid=rigid,
                                       reference_dofs=asm.reference_dofs, blocks=0)
    assert status == "failed" and res.relative[2] > RESIDUAL_TOL
    lam, _, res, status = warm_eigen_pairs(asm.K, asm.M, KEEP, start, rigid=rigid,
                                           reference_dofs=asm.reference_dofs)
    assert status == "warm" and res.accepted.all()
    assert np.abs(lam[:KEEP] / lam_c[:KEEP] - 1).max() < 1e-9


def test_without_a_gap_the_energy_norm_and_the_cold_sturm_check_decide(model, monkeypatch):
    # No Ritz value past the checked ones (width = count): no shift can be placed, and the
    # warm start falls back to K^+ (norm and blocks) and the Sturm count under the top
    # (two factorizations), which still catches the hole and agrees with the dense solve.
    _, asm, rigid, lam_c, V_c = model
    calls = []
    real = spla.splu
    monkeypatch.setattr(spla, "splu", lambda *a, **k: calls.append(1) or real(*a, **k))
    lam, _, res, status = warm_eigen_pairs(asm.K, asm.M, KEEP, V_c[:, :KEEP], rigid=rigid,
                                           reference_dofs=asm.reference_dofs, blocks=0)
    assert status == "warm" and res.accepted.all() and len(calls) == 2
    assert np.abs(lam / lam_c[:KEEP] - 1).max() < 1e-9  # the dense solve's round-off
    holed = np.delete(V_c[:, :KEEP + 1], 2, axis=1)
    *_, status = warm_eigen_pairs(asm.K, asm.M, KEEP, holed, rigid=rigid,
                                  reference_dofs=asm.reference_dofs, blocks=0)
    assert status == "missed"


def test_a_build_point_factors_twice_warm_or_cold(model, monkeypatch):
    # What a point of modal_db.build.solve_chain factors: the modes (a warm start K - sigma
    # M; a cold solve K and K - sigma M) and the inertial maps' static deflections (K^+):
    # a cold point hands its K^+ to the maps, a warm one has none and the maps factor K.
    # Two factorizations either way (three before, warm or cold). The maps are the same
    # numbers with the handed-over K^+ (the same factorization of the same K).
    from modal_db.inertial import inertial_maps

    st, asm, _, _, V_c = model
    calls = []
    real = spla.splu
    monkeypatch.setattr(spla, "splu", lambda *a, **k: calls.append(1) or real(*a, **k))
    G = body_axes(st, asm)
    shapes = V_c[:, :KEEP + OVERSAMPLE]
    for link, warm in ((None, False), (ChainLink(G, shapes, ChainLink(G, shapes)), True)):
        calls.clear()
        step = chain_step(st, asm, KEEP, True, link)
        maps = inertial_maps(st, asm, step.shapes, step.stiffness)
        assert step.warm == warm and len(calls) == 2
        assert (step.stiffness is None) == warm
    step = chain_step(st, asm, KEEP, True, None)
    handed = inertial_maps(st, asm, step.shapes, step.stiffness)
    own = inertial_maps(st, asm, step.shapes)
    for name in ("gyro", "accel_stiffness", "rate_stiffness"):
        assert np.array_equal(getattr(handed, name), getattr(own, name))
    assert maps.gyro.shape[1] == KEEP
