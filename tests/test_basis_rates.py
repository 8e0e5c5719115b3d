"""The basis-motion rates of the complete model against a basis known in closed form.

Psi(q1, q2) = R1(q1) R2(q2) with R1 = expm(q1 A), R2 = expm(q2 B), A and B antisymmetric, is
an orthonormal basis (M = I, every mode kept, so the stored overlaps resolve the identity
exactly). Its derivatives are closed forms: dPsi/dq1 = A Psi, dPsi/dq2 = R1 B R2,
d2Psi/dq1 dq2 = A R1 B R2, d2Psi/dq1^2 = A^2 Psi, d2Psi/dq2^2 = R1 B^2 R2. The grid's overlaps
C_ab = Psi_a^T Psi_b are computed exactly and handed to modal_db.database's differencing.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from modal_db.database import basis_rates, corner_steps, cross_rates
from modal_db.grid import grid_edges

RNG = np.random.default_rng(7)
N = 4


def _antisymmetric(scale: float) -> np.ndarray:
    X = RNG.standard_normal((N, N))
    return scale * (X - X.T) / 2


A, B = _antisymmetric(0.8), _antisymmetric(0.5)


def _psi(q1: float, q2: float) -> np.ndarray:
    return expm(q1 * A) @ expm(q2 * B)


@pytest.mark.parametrize("h", [0.04, 0.02])
def test_rates_against_the_closed_form(h):
    axes = (np.arange(6) * h, 0.3 + np.arange(5) * h * 1.3)  # uneven steps on both axes
    shape = tuple(len(a) for a in axes)
    pts = [(x, y) for x in axes[0] for y in axes[1]]
    psi = [_psi(*p) for p in pts]
    edges, _ = grid_edges(shape)
    overlaps = np.array([psi[a].T @ psi[b] for a, b in edges])
    g1, g2 = basis_rates(overlaps, corner_steps(edges, shape), axes)
    cross = cross_rates(g1, axes)
    worst = {"g1": 0.0, "g2": 0.0, "cross": 0.0}
    for p, (x, y) in enumerate(pts):
        i, j = np.unravel_index(p, shape)
        if i in (0, shape[0] - 1) or j in (0, shape[1] - 1):
            continue  # interior points: central differences (the ends are one-sided)
        R1, R2 = expm(x * A), expm(y * B)
        P = R1 @ R2
        exact = {"g1": (P.T @ A @ P, P.T @ R1 @ B @ R2),
                 "g2": (P.T @ A @ A @ P, P.T @ R1 @ B @ B @ R2),
                 "cross": P.T @ A @ R1 @ B @ R2}
        for d in range(2):
            worst["g1"] = max(worst["g1"], np.abs(g1[p, d] - exact["g1"][d]).max())
            worst["g2"] = max(worst["g2"], np.abs(g2[p, d] - exact["g2"][d]).max())
        worst["cross"] = max(worst["cross"], np.abs(cross[p, 0, 1] - exact["cross"]).max(),
                             np.abs(cross[p, 1, 0] - exact["cross"]).max())
        assert np.all(cross[p, 0, 0] == 0) and np.all(cross[p, 1, 1] == 0)
    print(h, worst)
    # Second-order differences: the errors fall as h^2 (achieved at h = 0.04: 2.9e-4, 1.7e-4
    # and 2.1e-4; quartered at h = 0.02); the bounds are about twice that, scaled by h^2.
    scale = (h / 0.04) ** 2
    assert worst["g1"] <= 6e-4 * scale
    assert worst["g2"] <= 4e-4 * scale
    assert worst["cross"] <= 5e-4 * scale
