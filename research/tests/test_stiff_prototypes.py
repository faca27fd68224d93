"""The stiff-method prototypes of ``research/stiff_methods.py`` do what they claim.

* The ARK5(4)8L[2]SA coefficients satisfy the additive Runge-Kutta order conditions (every
  bicoloured rooted tree up to order 5, both tableaux sharing the weights), the embedded weights
  those to order 4 — a typo in any coefficient breaks one of them.
* The closed-form implicit stress solve satisfies its equation, checked with the package's own
  right-hand side (whose 2/G-dependent part is ``(2/G) D^p``).
* Both integrators reach the tight reference on a stiff and a non-stiff case.
* The Hermite interpolants of the dense-output check are exact on polynomials of their degree.
"""

import itertools
from functools import cache

import baselines
import bench_throughput
import numpy as np
import pytest
import stiff_methods as stiff

from softparticles.kernels.model.layout import new_workspace
from softparticles.kernels.model.params import pack_params
from softparticles.kernels.model.rhs import compiled_rhs


@cache
def rooted_trees(n):
    """Rooted trees with ``n`` nodes, each a sorted tuple of its children's subtrees."""
    if n == 1:
        return ((),)
    found = set()

    def grow(remaining, smallest, children):
        if remaining == 0:
            found.add(tuple(sorted(children)))
            return
        for size in range(1, remaining + 1):
            for tree in rooted_trees(size):
                if smallest is None or (size, tree) >= smallest:
                    grow(remaining - size, (size, tree), [*children, tree])

    grow(n - 1, None, [])
    return tuple(sorted(found))


def tree_size(tree):
    return 1 + sum(tree_size(child) for child in tree)


def tree_density(tree):
    """gamma(t): the order condition of t is ``b . Phi(t) = 1 / gamma(t)``."""
    g = tree_size(tree)
    for child in tree:
        g *= tree_density(child)
    return g


def colourings(tree, n_colours):
    """Every colouring of the non-root nodes: nested tuples of ``(colour, subtree)``."""
    per_child = [[(c, sub) for c in range(n_colours) for sub in colourings(child, n_colours)]
                 for child in tree]
    return list(itertools.product(*per_child))


def elementary_weights(coloured, matrices):
    """Phi(t): the product over the root's children of ``A_colour Phi(child)``."""
    v = np.ones(matrices[0].shape[0])
    for colour, child in coloured:
        v = v * (matrices[colour] @ elementary_weights(child, matrices))
    return v


def worst_order_residual(matrices, weights, order):
    worst = 0.0
    for n in range(1, order + 1):
        for tree in rooted_trees(n):
            for coloured in colourings(tree, len(matrices)):
                residual = weights @ elementary_weights(coloured, matrices) - 1 / tree_density(tree)
                worst = max(worst, abs(residual))
    return worst


def test_tree_counts():
    assert [len(rooted_trees(n)) for n in range(1, 7)] == [1, 1, 2, 4, 9, 20]


def test_ark5_coefficients_satisfy_the_additive_order_conditions():
    pair = [stiff.ARK_EXPLICIT, stiff.ARK_IMPLICIT]
    embedded = stiff.ARK_WEIGHTS - stiff.ARK_ERROR
    assert worst_order_residual(pair, stiff.ARK_WEIGHTS, 5) < 1e-14
    assert worst_order_residual(pair, embedded, 4) < 1e-14
    assert worst_order_residual(pair, embedded, 5) > 1e-4  # a 4th-order estimate, not 5th
    assert np.allclose(np.diag(stiff.ARK_IMPLICIT)[1:], stiff.ARK_GAMMA)
    assert np.allclose(stiff.ARK_IMPLICIT.sum(axis=1), stiff.ARK_NODES)


def test_relaxation_solve_satisfies_its_equation():
    rng = np.random.default_rng(8)
    ws = new_workspace()
    l0 = np.zeros((3, 3))
    l0[0, 1] = 1.0
    l0[1, 0] = -0.4
    l0[0, 0], l0[1, 1] = 0.3, -0.3
    for _ in range(20):
        x = np.concatenate([rng.normal(scale=0.8, size=3), rng.normal(size=3)])
        c = 10.0 ** rng.uniform(-2.0, 3.0)
        y = x.copy()
        stiff.solve_relaxation_2d(y, c, l0, ws)
        np.testing.assert_array_equal(y[:3], x[:3])
        with_relaxation = np.empty(6)
        without = np.empty(6)
        compiled_rhs(2)(0.0, y, with_relaxation, pack_params(2.0, l0), ws)  # 2/G = 1
        compiled_rhs(2)(0.0, y, without, pack_params(np.inf, l0), ws)  # 2/G = 0
        d_lab = with_relaxation[3:] - without[3:]  # D^p at y, lab frame (11, 22, 12)
        np.testing.assert_allclose(y[3:] - x[3:], c * d_lab, rtol=1e-11,
                                   atol=1e-12 * max(1.0, np.abs(y[3:]).max()))


@pytest.mark.parametrize("g", [0.02, 1.0])
def test_prototypes_reach_the_reference(g):
    cases = bench_throughput.case_table([g], [0.3], [np.nan], [45.0], [0.0])
    geom = baselines.case_geometry(cases.iloc[0], 2)
    ref, _ = baselines.reference(2, geom, 10.0)
    y0 = baselines.initial_y(2, geom)
    l0 = np.ascontiguousarray(geom["l0"])
    runs = {
        "ark5": stiff.ark5_integrate(y0, l0, g, 10.0, 1e-9, 1e-12, stiff.ARK_EXPLICIT,
                                     stiff.ARK_IMPLICIT, stiff.ARK_WEIGHTS, stiff.ARK_ERROR),
        "extrapolation": stiff.extrapolation_integrate(y0, l0, g, 10.0, 1e-9, 1e-12, 8,
                                                       np.empty((0, 7))),
    }
    for name, (y, *_counts, ok) in runs.items():
        assert ok, name
        err = baselines.relative_error(baselines.observables_from_y(2, y), ref)
        assert err < 2e-7, name


@pytest.mark.parametrize("quintic", [False, True])
def test_hermite_interpolants_are_exact_on_polynomials_of_their_degree(quintic):
    rng = np.random.default_rng(9)
    p = np.polynomial.Polynomial(rng.normal(size=6 if quintic else 4))
    d1, d2 = p.deriv(), p.deriv(2)
    t0, h = 0.3, 0.7
    for s in (0.1, 0.5, 0.9):
        value = stiff._hermite(p(t0), p(t0 + h), d1(t0), d1(t0 + h), d2(t0), d2(t0 + h), h, s,
                               quintic)
        assert value == pytest.approx(p(t0 + s * h), abs=1e-13)
