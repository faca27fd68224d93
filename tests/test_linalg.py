import numpy as np
import pytest

from softparticles.kernels.math.linalg import (
    eigh3,
    eigh3_fast,
    solve3,
    sym_from_frame3,
    sym_to_frame3,
    to_frame3,
)


def _random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


@pytest.mark.parametrize("solver", [eigh3, eigh3_fast])
@pytest.mark.parametrize(
    "eigenvalues",
    [(3.0, -1.0, 0.5), (1.0, 1.0, 1.0), (1.0, 1.0 + 1e-12, -2.0), (0.0, 0.0, 0.0), (1e3, 1e-3, 0.0),
     (-13.8, 6.9, 6.9), (2.0, 2.0 - 2e-3, 0.1), (5.0, 1e-3, -1e-3), (0.3, 0.2, 0.1)],
)
def test_eigh3_reconstructs_and_is_a_rotation(solver, eigenvalues):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = _random_rotation(rng)
        m = q @ np.diag(eigenvalues) @ q.T
        work = m.copy()
        w = np.zeros(3)
        v = np.zeros((3, 3))
        solver(work, w, v)
        scale = max(1.0, np.max(np.abs(eigenvalues)))
        np.testing.assert_allclose(v @ np.diag(w) @ v.T, m, atol=1e-14 * scale)
        np.testing.assert_allclose(v.T @ v, np.eye(3), atol=1e-14)
        assert np.linalg.det(v) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(np.sort(w), np.sort(eigenvalues), atol=1e-14 * scale)


def test_frame_changes_match_numpy_and_are_inverse_and_solve3():
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = _random_rotation(rng)
        m = rng.normal(size=(3, 3))
        sym = m + m.T
        out = np.full((3, 3), np.nan)
        to_frame3(q, m, out)
        np.testing.assert_allclose(out, q.T @ m @ q, atol=1e-14)
        sym_to_frame3(q, sym, out)
        np.testing.assert_allclose(out, q.T @ sym @ q, atol=1e-14)
        assert np.array_equal(out, out.T)
        back = np.full((3, 3), np.nan)
        sym_from_frame3(q, out, back)
        np.testing.assert_allclose(back, sym, atol=1e-14)
        np.testing.assert_allclose(back, q @ out @ q.T, atol=1e-14)
        assert np.array_equal(back, back.T)
        # The symmetric variants read the upper triangle only.
        lower_garbage = np.triu(sym) + np.tril(rng.normal(size=(3, 3)), -1)
        sym_to_frame3(q, lower_garbage, out)
        np.testing.assert_allclose(out, q.T @ sym @ q, atol=1e-14)
    a = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    r = rng.normal(size=3)
    x = np.zeros(3)
    solve3(a, r, x)
    np.testing.assert_allclose(x, np.linalg.solve(a, r), rtol=1e-13)
