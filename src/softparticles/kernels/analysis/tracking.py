"""Axis labels that follow the particle continuously, and its orientation angles.

The eigen-decomposition of the shape tensor returns the axes in no particular order and with
arbitrary signs. :func:`match_frame` assigns them to the labels a, b, c (columns 0, 1, 2 of a
frame ``e``) by maximal overlap with the frame of the previous accepted step, and picks signs
continuously, so a label never jumps to another axis because of a change of length order.

Labels whose axes were still (nearly) equal at the previous step carry no direction to follow.
When such a group splits, the rule of the paper's figures for an initially round particle
applies: c is the axis closest to x3 and, of the others, a is the longer. While axes stay equal
(a spheroid in an axisymmetric flow), their directions are kept as close as possible to the
previous ones instead of the eigen-solver's arbitrary choice.

Orientation angles (documented convention): ``e = Rz(theta) @ Ry(-phi) @ Rx(psi)``; theta is
the azimuth of axis a in the x1-x2 plane from x1 (unwrapped, so a tumbling particle shows a
steadily decreasing theta), phi its elevation out of the flow plane, psi the roll of b and c
about a.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ..model.layout import eig_log_shape
from ..ode.dense import dense_eval

# Two axes whose log squared lengths differ by less than this are treated as equal: the
# eigenvectors of such a pair are not determined (relative axis difference ~5e-10).
DEGENERATE = 1e-9
# Axes whose log squared lengths differed by less than this at the previous step are unresolved:
# their labels are (re)assigned by the round-particle rule instead of by continuity.
UNRESOLVED = 1e-6

# Within one step the labelled axes may turn by at most acos(MIN_OVERLAP) (~26 degrees);
# a larger turn is resolved by bisecting the step on its dense output, down to MIN_SUBSTEP.
MIN_OVERLAP = 0.9
MIN_SUBSTEP = 1e-9

_PERMS3 = ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))


@jit(inline="always")
def _dot_cols(e, i, q, j):
    return e[0, i] * q[0, j] + e[1, i] * q[1, j] + e[2, i] * q[2, j]


@jit
def _det3(e):
    return (
        e[0, 0] * (e[1, 1] * e[2, 2] - e[1, 2] * e[2, 1])
        - e[0, 1] * (e[1, 0] * e[2, 2] - e[1, 2] * e[2, 0])
        + e[0, 2] * (e[1, 0] * e[2, 1] - e[1, 1] * e[2, 0])
    )


@jit(inline="always")
def _align_pair(e_new, i, j, e_prev):
    """Rotate columns i, j of e_new within their plane to best match those of e_prev."""
    ii = _dot_cols(e_new, i, e_prev, i)
    ji = _dot_cols(e_new, j, e_prev, i)
    ij = _dot_cols(e_new, i, e_prev, j)
    jj = _dot_cols(e_new, j, e_prev, j)
    alpha = math.atan2(ji - ij, ii + jj)
    c = math.cos(alpha)
    s = math.sin(alpha)
    for r in range(3):
        vi = e_new[r, i]
        vj = e_new[r, j]
        e_new[r, i] = c * vi + s * vj
        e_new[r, j] = -s * vi + c * vj


@jit
def _sign_by_convention(e_new, label):
    """Sign of an unresolved label: a along +x1 (else +x2), c along +x3 (else +x1)."""
    if label == 2:
        ref = e_new[2, 2] if abs(e_new[2, 2]) > 1e-12 else e_new[0, 2]
    else:
        ref = e_new[0, label] if abs(e_new[0, label]) > 1e-12 else e_new[1, label]
    if ref < 0.0:
        for r in range(3):
            e_new[r, label] = -e_new[r, label]


@jit
def _best_permutation(n, e_prev, q):
    """Index into ``_PERMS3`` (or of the 2-D pair) of the eigenvectors' best match to e_prev."""
    best = -1.0
    best_p = 0
    n_perm = 6 if n == 3 else 2
    for ip in range(n_perm):
        if n == 3:
            perm = _PERMS3[ip]
        else:
            perm = (0, 1, 2) if ip == 0 else (1, 0, 2)
        score = 0.0
        for lab in range(n):
            score += abs(_dot_cols(e_prev, lab, q, perm[lab]))
        if score > best:
            best = score
            best_p = ip
    return best_p


@jit
def _round_particle_rule(u01, u02, u12, e_new, mu_new):
    """Inside an unresolved group: c is the axis closest to x3, then a the longer."""
    if u02 and u12:
        c_lab = 2
        for lab in range(2):
            if abs(e_new[2, lab]) > abs(e_new[2, c_lab]):
                c_lab = lab
        _swap(e_new, mu_new, c_lab, 2)
    elif u02 or u12:
        other = 0 if u02 else 1
        if abs(e_new[2, other]) > abs(e_new[2, 2]):
            _swap(e_new, mu_new, other, 2)
    if u01 and mu_new[1] > mu_new[0]:
        _swap(e_new, mu_new, 0, 1)


@jit
def _choose_signs(n, unresolved0, unresolved1, unresolved2, e_prev, e_new):
    """Signs: continuity for resolved labels, convention for unresolved ones; a proper frame."""
    for lab in range(n):
        unresolved = unresolved0 if lab == 0 else (unresolved1 if lab == 1 else unresolved2)
        if unresolved:
            _sign_by_convention(e_new, lab)
        elif _dot_cols(e_new, lab, e_prev, lab) < 0.0:
            for r in range(3):
                e_new[r, lab] = -e_new[r, lab]
    if n == 2:
        for r in range(3):
            e_new[r, 2] = 1.0 if r == 2 else 0.0
        e_new[2, 0] = 0.0
        e_new[2, 1] = 0.0
        e_new[0, 1] = -e_new[1, 0]
        e_new[1, 1] = e_new[0, 0]
    elif _det3(e_new) < 0.0:
        flip = 1
        if not unresolved1:
            flip = 2 if unresolved2 else (0 if unresolved0 else 1)
        for r in range(3):
            e_new[r, flip] = -e_new[r, flip]


@jit
def _keep_equal_axes(n, e_prev, mu_new, e_new):
    """Equal axes carry no direction: keep theirs where they were."""
    d01 = abs(mu_new[0] - mu_new[1]) < DEGENERATE
    if n == 3:
        d02 = abs(mu_new[0] - mu_new[2]) < DEGENERATE
        d12 = abs(mu_new[1] - mu_new[2]) < DEGENERATE
        if (d01 and d02) or (d01 and d12) or (d02 and d12):
            for r in range(3):
                for c in range(3):
                    e_new[r, c] = e_prev[r, c]
            return
        if d01:
            _align_pair(e_new, 0, 1, e_prev)
        elif d02:
            _align_pair(e_new, 0, 2, e_prev)
        elif d12:
            _align_pair(e_new, 1, 2, e_prev)
    elif d01:
        for r in range(3):
            for c in range(3):
                e_new[r, c] = e_prev[r, c]


@jit
def match_frame(dim, e_prev, mu_prev, established, q, mu, e_new, mu_new):
    """Label the eigen-pairs ``(q, mu)`` continuously from the previous labelled frame.

    Parameters
    ----------
    dim : int
        2 or 3. In 2-D only columns 0 and 1 (upper-left block) are labelled; column 2 is x3.
    e_prev : float64[3, 3]
        Previous labelled frame (columns a, b, c).
    mu_prev : float64[3]
        Previous labelled log squared semi-axes.
    established : int64[3]
        Per pair (ab, ac, bc): 1 once the two axes have ever been resolved. Only pairs never
        resolved (an initially round particle) are labelled by the round-particle rule; a pair
        that later passes through equal lengths keeps its labels by continuity.
    q, mu : float64[3, 3], float64[3]
        Eigenvectors (columns) and eigenvalues of ``log A`` from the eigen-solver.
    e_new, mu_new : float64[3, 3], float64[3]
        Output labelled frame (a proper rotation) and log squared semi-axes.
    """
    n = dim
    best_p = _best_permutation(n, e_prev, q)
    perm = _PERMS3[best_p] if n == 3 else ((0, 1, 2) if best_p == 0 else (1, 0, 2))
    for lab in range(3):
        src = perm[lab] if lab < n else 2
        mu_new[lab] = mu[src]
        for r in range(3):
            e_new[r, lab] = q[r, src]

    u01 = established[0] == 0 and abs(mu_prev[0] - mu_prev[1]) < UNRESOLVED
    u02 = n == 3 and established[1] == 0 and abs(mu_prev[0] - mu_prev[2]) < UNRESOLVED
    u12 = n == 3 and established[2] == 0 and abs(mu_prev[1] - mu_prev[2]) < UNRESOLVED
    n_unresolved = (1 if u01 else 0) + (1 if u02 else 0) + (1 if u12 else 0)
    if n_unresolved >= 2:
        u01 = True
        u02 = n == 3
        u12 = n == 3
    _round_particle_rule(u01, u02, u12, e_new, mu_new)
    _choose_signs(n, u01 or u02, u01 or u12, u02 or u12, e_prev, e_new)
    _keep_equal_axes(n, e_prev, mu_new, e_new)


@jit
def update_established(dim, mu, established):
    """Mark the axis pairs (ab, ac, bc) whose lengths are now resolved."""
    if abs(mu[0] - mu[1]) >= UNRESOLVED:
        established[0] = 1
    if dim == 3:
        if abs(mu[0] - mu[2]) >= UNRESOLVED:
            established[1] = 1
        if abs(mu[1] - mu[2]) >= UNRESOLVED:
            established[2] = 1


@jit(inline="always")
def _swap(e, mu, i, j):
    for r in range(3):
        v = e[r, i]
        e[r, i] = e[r, j]
        e[r, j] = v
    m = mu[i]
    mu[i] = mu[j]
    mu[j] = m


@jit
def unwrap_angle(angle, reference):
    """``angle + 2 pi k`` closest to ``reference``."""
    two_pi = 2.0 * math.pi
    return angle + two_pi * math.floor((reference - angle) / two_pi + 0.5)


@jit
def frame_angles(e):
    """``(theta, phi, psi)`` with ``e = Rz(theta) Ry(-phi) Rx(psi)``; theta in (-pi, pi]."""
    theta = math.atan2(e[1, 0], e[0, 0])
    phi = math.asin(max(-1.0, min(1.0, e[2, 0])))
    psi = math.atan2(e[2, 1], e[2, 2])
    return theta, phi, psi


@jit(allocates=True)
def new_tracking_workspace():
    """Scratch for :func:`follow_labels`: ``(y, m, q, mu, e_try, mu_try)``."""
    return (np.empty(12), np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty((3, 3)),
            np.empty(3))


@jit
def _turn_quality(dim, e_from, mu_from, e_to, mu_to):
    """Smallest |cos| of the turn of a resolved label between two labelled frames.

    Returns 0 when two resolved labels swap length order: that is either an exact crossing
    (directions continuous, to be confirmed on a shorter piece) or an avoided crossing that
    the piece is too long to resolve; bisection tells them apart.
    """
    worst = 1.0
    for lab in range(dim):
        resolved = True
        for other in range(dim):
            if other != lab and abs(mu_from[lab] - mu_from[other]) < UNRESOLVED:
                resolved = False
        if resolved:
            worst = min(worst, abs(_dot_cols(e_from, lab, e_to, lab)))
            for other in range(lab + 1, dim):
                if (mu_from[lab] > mu_from[other]) != (mu_to[lab] > mu_to[other]):
                    worst = 0.0
    return worst


@jit
def turns_in_one_piece(dim, e, mu_lab, established, q_to, mu_to, tws):
    """True when :func:`follow_labels` would reach ``(q_to, mu_to)`` without bisecting.

    That is, when no resolved label turns by more than ``acos(MIN_OVERLAP)`` and no two swap
    length order, so the interior of the step does not matter to the labels. Uses the
    ``e_try, mu_try`` scratch of ``tws``.
    """
    e_try, mu_try = tws[4], tws[5]
    match_frame(dim, e, mu_lab, established, q_to, mu_to, e_try, mu_try)
    return _turn_quality(dim, e, mu_lab, e_try, mu_try) >= MIN_OVERLAP


@jit
def follow_labels(dim, h, y, dense, s_from, s_to, e, mu_lab, established, q_to, mu_to, theta, tws):
    """Carry the labelled frame from ``t + s_from h`` to ``t + s_to h`` within an accepted step.

    Parameters
    ----------
    dim : int
    h : float
        Step size; ``y`` is the step's start state, ``dense`` its continuous extension
        (:mod:`.dense`).
    s_from, s_to : float
        Fractions of the step, ``s_from < s_to <= 1``.
    e, mu_lab : float64[3, 3], float64[3]
        Labelled frame at ``s_from``; overwritten with the one at ``s_to``.
    established : int64[3]
        See :func:`match_frame`; updated.
    q_to, mu_to : float64[3, 3], float64[3]
        Raw eigen-decomposition of ``log A`` at ``s_to``.
    theta : float64[1]
        Unwrapped azimuth of axis a, updated piece by piece (each piece turns < 26 degrees).
    tws : tuple
        From :func:`new_tracking_workspace`.

    Notes
    -----
    Where the axes turn fast compared with the step (a nearly round passage, where the long
    axis swings round quickly), the step is bisected on its dense output until every piece
    turns the labels by less than ``acos(MIN_OVERLAP)``, so the labels follow the continuous
    branch whatever the step size: in an avoided crossing the long axis stays long and swings,
    in an exact (symmetry-protected) crossing the lengths cross and the directions stay.
    """
    y_mid, m, q_mid, mu_mid, e_try, mu_try = tws
    s_lo = s_from
    s_hi = s_to
    target_reached = False
    while not target_reached:
        q_at, mu_at = q_to, mu_to
        if s_hi != s_to:
            dense_eval(s_hi, h, y, dense, y_mid)
            eig_log_shape(dim, y_mid, m, q_mid, mu_mid)
            q_at, mu_at = q_mid, mu_mid
        match_frame(dim, e, mu_lab, established, q_at, mu_at, e_try, mu_try)
        if (_turn_quality(dim, e, mu_lab, e_try, mu_try) >= MIN_OVERLAP
                or s_hi - s_lo <= MIN_SUBSTEP):
            for r in range(3):
                mu_lab[r] = mu_try[r]
                for c in range(3):
                    e[r, c] = e_try[r, c]
            theta[0] = unwrap_angle(math.atan2(e[1, 0], e[0, 0]), theta[0])
            update_established(dim, mu_lab, established)
            s_lo = s_hi
            if s_lo >= s_to:
                target_reached = True
            else:
                s_hi = s_to
        else:
            s_hi = 0.5 * (s_lo + s_hi)


@jit
def start_labels(dim, e, mu_lab, established, q, mu, e_tmp, mu_tmp):
    """Label the initial eigen-decomposition ``(q, mu)`` against the user's frame ``e``.

    ``e``/``mu_lab`` hold the initial frame and log squared axes in label order and are
    overwritten with the labelled ones; ``established`` is initialised. Returns theta.
    """
    update_established(dim, mu_lab, established)
    match_frame(dim, e, mu_lab, established, q, mu, e_tmp, mu_tmp)
    for r in range(3):
        mu_lab[r] = mu_tmp[r]
        for c in range(3):
            e[r, c] = e_tmp[r, c]
    update_established(dim, mu_lab, established)
    return math.atan2(e[1, 0], e[0, 0])
