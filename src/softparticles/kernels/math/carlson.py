"""Carlson's symmetric elliptic integrals R_F and R_D (DLMF 19.16, algorithm of DLMF 19.36).

The depolarization integrals of an ellipsoid (Mura's ``I_i``) are R_D's of the squared semi-axes,
and the mixed integrals ``I_ij`` are derivatives of R_D. The three R_D's an ellipsoid needs share
one duplication sequence, so :func:`carlson_rd_cyclic` computes them in one loop; for nearly equal
axes :func:`carlson_rd_dx` differentiates the same algorithm (forward mode) instead of forming a
divided difference that cancels.
"""

from __future__ import annotations

import math

from ..._jit import jit

# Stop duplicating when the relative spread of the arguments is below this; the fifth-degree
# Taylor series then leaves an error of order SPREAD**6, far below double precision.
_SPREAD = 1.5e-3
_MAX_DUPLICATIONS = 60


@jit
def carlson_rf(x, y, z):
    """Carlson's R_F(x, y, z) = 1/2 int_0^inf dt / sqrt((t+x)(t+y)(t+z)) (DLMF 19.16.1).

    At most one argument may be zero; all must be non-negative.
    """
    for _ in range(_MAX_DUPLICATIONS):
        sx = math.sqrt(x)
        sy = math.sqrt(y)
        sz = math.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        x = 0.25 * (x + lam)
        y = 0.25 * (y + lam)
        z = 0.25 * (z + lam)
        lo = min(x, y, z)
        hi = max(x, y, z)
        if hi - lo < _SPREAD * lo:
            break
    a = (x + y + z) / 3.0
    dx = (a - x) / a
    dy = (a - y) / a
    dz = -(dx + dy)
    e2 = dx * dy - dz * dz
    e3 = dx * dy * dz
    series = (
        1.0
        - e2 / 10.0
        + e3 / 14.0
        + e2 * e2 / 24.0
        - 3.0 * e2 * e3 / 44.0
    )
    return series / math.sqrt(a)


@jit
def _rd_series(x, y, z):
    """DLMF 19.36.2 Taylor series of R_D about the mean, times A^-3/2."""
    a = (x + y + 3.0 * z) / 5.0
    dx = (a - x) / a
    dy = (a - y) / a
    dz = -(dx + dy) / 3.0
    xy = dx * dy
    zz = dz * dz
    e2 = xy - 6.0 * zz
    e3 = (3.0 * xy - 8.0 * zz) * dz
    e4 = 3.0 * (xy - zz) * zz
    e5 = xy * zz * dz
    series = (
        1.0
        - 3.0 * e2 / 14.0
        + e3 / 6.0
        + 9.0 * e2 * e2 / 88.0
        - 3.0 * e4 / 22.0
        - 9.0 * e2 * e3 / 52.0
        + 3.0 * e5 / 26.0
    )
    return series / (a * math.sqrt(a))


@jit
def carlson_rd(x, y, z):
    """Carlson's R_D(x, y, z) = 3/2 int_0^inf dt / ((t+z) sqrt((t+x)(t+y)(t+z))) (DLMF 19.16.5).

    x and y non-negative (at most one zero), z positive.
    """
    tail = 0.0
    fac = 1.0
    for _ in range(_MAX_DUPLICATIONS):
        sx = math.sqrt(x)
        sy = math.sqrt(y)
        sz = math.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        tail += fac / (sz * (z + lam))
        fac *= 0.25
        x = 0.25 * (x + lam)
        y = 0.25 * (y + lam)
        z = 0.25 * (z + lam)
        lo = min(x, y, z)
        hi = max(x, y, z)
        if hi - lo < _SPREAD * lo:
            break
    return fac * _rd_series(x, y, z) + 3.0 * tail


@jit
def carlson_rd_cyclic(x1, x2, x3):
    """The three R_D's of an ellipsoid in one duplication loop.

    Returns ``(R_D(x2, x3, x1), R_D(x3, x1, x2), R_D(x1, x2, x3))``: entry i has x_i in the
    distinguished third slot. The duplication map is symmetric in its arguments, so the three
    sequences coincide and only the tail sums and the final series differ.
    """
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    fac = 1.0
    for _ in range(_MAX_DUPLICATIONS):
        s1 = math.sqrt(x1)
        s2 = math.sqrt(x2)
        s3 = math.sqrt(x3)
        lam = s1 * s2 + s2 * s3 + s3 * s1
        t1 += fac / (s1 * (x1 + lam))
        t2 += fac / (s2 * (x2 + lam))
        t3 += fac / (s3 * (x3 + lam))
        fac *= 0.25
        x1 = 0.25 * (x1 + lam)
        x2 = 0.25 * (x2 + lam)
        x3 = 0.25 * (x3 + lam)
        lo = min(x1, x2, x3)
        hi = max(x1, x2, x3)
        if hi - lo < _SPREAD * lo:
            break
    rd1 = fac * _rd_series(x2, x3, x1) + 3.0 * t1
    rd2 = fac * _rd_series(x3, x1, x2) + 3.0 * t2
    rd3 = fac * _rd_series(x1, x2, x3) + 3.0 * t3
    return rd1, rd2, rd3


@jit
def carlson_rd_dx(x, y, z):
    """Partial derivative dR_D(x, y, z)/dx by forward-mode differentiation of the duplication.

    Equals -3/4 int_0^inf (t+x)^-3/2 (t+y)^-1/2 (t+z)^-3/2 dt; regular when x = z, where the
    divided difference (R_D(y, x, z) - R_D(y, z, x)) / (x - z) would cancel.
    """
    dx = 1.0
    dy = 0.0
    dz = 0.0
    tail = 0.0
    dtail = 0.0
    fac = 1.0
    for _ in range(_MAX_DUPLICATIONS):
        sx = math.sqrt(x)
        sy = math.sqrt(y)
        sz = math.sqrt(z)
        dsx = 0.5 * dx / sx
        dsy = 0.5 * dy / sy
        dsz = 0.5 * dz / sz
        lam = sx * sy + sy * sz + sz * sx
        dlam = dsx * (sy + sz) + dsy * (sx + sz) + dsz * (sx + sy)
        den = sz * (z + lam)
        dden = dsz * (z + lam) + sz * (dz + dlam)
        tail += fac / den
        dtail -= fac * dden / (den * den)
        fac *= 0.25
        x = 0.25 * (x + lam)
        y = 0.25 * (y + lam)
        z = 0.25 * (z + lam)
        dx = 0.25 * (dx + dlam)
        dy = 0.25 * (dy + dlam)
        dz = 0.25 * (dz + dlam)
        lo = min(x, y, z)
        hi = max(x, y, z)
        if hi - lo < _SPREAD * lo:
            break
    a = (x + y + 3.0 * z) / 5.0
    da = (dx + dy + 3.0 * dz) / 5.0
    ex = (a - x) / a
    ey = (a - y) / a
    dex = (x * da - dx * a) / (a * a)
    dey = (y * da - dy * a) / (a * a)
    ez = -(ex + ey) / 3.0
    dez = -(dex + dey) / 3.0
    xy = ex * ey
    dxy = dex * ey + ex * dey
    zz = ez * ez
    dzz = 2.0 * ez * dez
    e2 = xy - 6.0 * zz
    de2 = dxy - 6.0 * dzz
    e3 = (3.0 * xy - 8.0 * zz) * ez
    de3 = (3.0 * dxy - 8.0 * dzz) * ez + (3.0 * xy - 8.0 * zz) * dez
    e4 = 3.0 * (xy - zz) * zz
    de4 = 3.0 * ((dxy - dzz) * zz + (xy - zz) * dzz)
    e5 = xy * zz * ez
    de5 = dxy * zz * ez + xy * dzz * ez + xy * zz * dez
    series = (
        1.0
        - 3.0 * e2 / 14.0
        + e3 / 6.0
        + 9.0 * e2 * e2 / 88.0
        - 3.0 * e4 / 22.0
        - 9.0 * e2 * e3 / 52.0
        + 3.0 * e5 / 26.0
    )
    dseries = (
        -3.0 * de2 / 14.0
        + de3 / 6.0
        + 9.0 * 2.0 * e2 * de2 / 88.0
        - 3.0 * de4 / 22.0
        - 9.0 * (de2 * e3 + e2 * de3) / 52.0
        + 3.0 * de5 / 26.0
    )
    a32 = a * math.sqrt(a)
    dvalue_series = dseries / a32 - 1.5 * series * da / (a32 * a)
    return fac * dvalue_series + 3.0 * dtail
