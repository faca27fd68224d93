"""Shape tensors P, R (3.17): closed form vs quadrature, limits, symmetries."""

import numpy as np
import pytest

import naive
from softparticles import shape_tensors
from softparticles.kernels.math.shape_tensors import (
    shape_coefficients_3d,
    shape_coefficients_quadrature_3d,
)


def _coefficients(kernel, axes):
    x = np.asarray(axes, float) ** 2
    p = np.zeros((3, 3))
    ps = np.zeros(3)
    rs = np.zeros(3)
    if kernel is shape_coefficients_3d:
        kernel(x, p, ps, rs, np.zeros(3), np.zeros(3))
    else:
        kernel(x, p, ps, rs, np.zeros(3))
    return np.concatenate([p.ravel(), ps, rs])


def _axis_cases():
    cases = []
    for ratio in (1.0, 1.0 + 1e-9, 1.0 + 1e-6, 1.001, 1.5, 10.0, 100.0, 1e3):
        cases += [(ratio, 1.0, 1.0), (ratio, ratio, 1.0), (ratio, np.sqrt(ratio), 1.0),
                  (1.0, ratio, 1.0 + 1e-9 * ratio)]
    rng = np.random.default_rng(5)
    cases += [tuple(10.0 ** rng.uniform(0, 3, 3)) for _ in range(40)]
    return cases


@pytest.mark.parametrize("axes", _axis_cases())
def test_closed_form_matches_sphere_quadrature_to_1e12(axes):
    closed = _coefficients(shape_coefficients_3d, axes)
    quad = _coefficients(shape_coefficients_quadrature_3d, axes)
    np.testing.assert_allclose(closed, quad, rtol=0, atol=1e-12)


def test_closed_form_continuous_through_equal_axes():
    # The divided difference switches to the R_D derivative below a relative gap of 1e-2.
    for gap in (1.2e-2, 1e-2, 0.99e-2, 1e-5, 1e-9, 1e-13, 0.0):
        a = _coefficients(shape_coefficients_3d, (2.0, 2.0 * (1 + gap), 1.0))
        b = _coefficients(shape_coefficients_3d, (2.0, 2.0, 1.0))
        assert np.max(np.abs(a - b)) < 3.0 * gap + 1e-15


@pytest.mark.parametrize(
    "axes", [(1.0, 1.0, 1.0), (3.0, 1.5, 0.7), (5.0, 1.0, 1.0), (2.0, 2.0, 0.4)]
)
def test_against_brute_quadrature_of_the_definition_in_a_rotated_frame(axes):
    rng = np.random.default_rng(6)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    z = q @ np.diag(axes) @ q.T
    p_ref, r_ref = naive.shape_tensors_quadrature_3d(z)
    for method in ("closed_form", "quadrature"):
        p, r = shape_tensors(axes, method=method, orientation=q)
        np.testing.assert_allclose(p, p_ref, atol=1e-12)
        np.testing.assert_allclose(r, r_ref, atol=1e-12)


def test_sphere_and_circle():
    k3 = naive.deviatoric_projector(3)
    k2 = naive.deviatoric_projector(2)
    for method in ("closed_form", "quadrature"):
        p, r = shape_tensors((1.3, 1.3, 1.3), method=method)
        np.testing.assert_allclose(p, k3 / 5, atol=1e-14)
        np.testing.assert_allclose(r, 0.0, atol=1e-14)
    p, r = shape_tensors((0.7, 0.7))
    np.testing.assert_allclose(p, k2 / 4, atol=1e-15)
    np.testing.assert_allclose(r, 0.0, atol=1e-15)


@pytest.mark.parametrize("ratio", [1.0, 0.5, 0.1, 1e-3])
def test_2d_closed_form_matches_quadrature_of_a5_a6(ratio):
    p, r = shape_tensors((1.0, ratio))
    n = max(256, int(40 / ratio))
    p_ref, r_ref = naive.shape_tensors_quadrature_2d(np.diag([1.0, ratio]), n=n)
    np.testing.assert_allclose(p, p_ref, atol=1e-12)
    np.testing.assert_allclose(r, r_ref, atol=1e-12)


def test_3d_tends_to_2d_as_c_grows():
    p2, r2 = shape_tensors((2.0, 0.5))
    errors = []
    for c in (1e2, 1e3, 1e4):
        p3, r3 = shape_tensors((2.0, 0.5, c))
        errors.append(max(np.max(np.abs(p3[:2, :2, :2, :2] - p2)),
                          np.max(np.abs(r3[:2, :2, :2, :2] - r2))))
    assert errors[-1] < 1e-6
    assert errors[0] > errors[1] > errors[2]


@pytest.mark.parametrize("axes", [(3.0, 1.5, 0.7), (1e3, 2.0, 1.0), (1.0, 1.0, 0.01), (2.0, 0.5)])
def test_symmetries(axes):
    rng = np.random.default_rng(7)
    dim = len(axes)
    q, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    p, r = shape_tensors(axes, orientation=q if dim == 3 else np.arctan2(q[1, 0], q[0, 0]))
    eye = np.eye(dim)
    np.testing.assert_allclose(p, p.transpose(1, 0, 2, 3), atol=1e-15)  # minor
    np.testing.assert_allclose(p, p.transpose(0, 1, 3, 2), atol=1e-15)  # minor
    np.testing.assert_allclose(p, p.transpose(2, 3, 0, 1), atol=1e-14)  # major
    np.testing.assert_allclose(np.einsum("ijkk->ij", p), 0.0, atol=1e-14)  # P:I = 0
    np.testing.assert_allclose(np.einsum("iikl->kl", p), 0.0, atol=1e-14)  # trace-free output
    np.testing.assert_allclose(r, -r.transpose(1, 0, 2, 3), atol=1e-15)  # antisymmetric
    np.testing.assert_allclose(r, r.transpose(0, 1, 3, 2), atol=1e-15)
    np.testing.assert_allclose(np.einsum("ijkl,kl->ij", r, eye), 0.0, atol=1e-14)


def test_depolarization_integrals_sum_to_four_pi_and_match_quad():
    from softparticles.kernels.math.shape_tensors import PAIR_I, PAIR_J, depolarization_integrals

    for axes in [(3.0, 1.5, 0.7), (1e3, 1.0, 1.0), (1.0, 1.0, 1.0 + 1e-9)]:
        x = np.asarray(axes) ** 2
        i1 = np.zeros(3)
        i2 = np.zeros(3)
        depolarization_integrals(x, i1, i2)
        ref_i, ref_ij = naive.depolarization_integrals(axes)
        assert i1.sum() == pytest.approx(4 * np.pi, rel=1e-15)
        np.testing.assert_allclose(i1, ref_i, rtol=1e-11)
        pairs = [ref_ij[i, j] for i, j in zip(PAIR_I, PAIR_J, strict=True)]
        np.testing.assert_allclose(i2, pairs, rtol=1e-11)


def test_bad_axes_are_refused():
    with pytest.raises(ValueError, match="axes"):
        shape_tensors((1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="axes"):
        shape_tensors((1.0, np.nan))
    with pytest.raises(ValueError, match="method"):
        shape_tensors((1.0, 2.0, 3.0), method="exact")
