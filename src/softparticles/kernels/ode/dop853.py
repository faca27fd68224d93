"""Explicit adaptive Dormand-Prince 8(5,3) stepper (``DOP853``).

Coefficients, the combined 5th/3rd-order error estimate, the step-size controller and the
seventh-order continuous extension are those of Hairer's ``dop853.f`` (Hairer, Norsett & Wanner,
*Solving ODEs I*, sec. II.5 and II.10; the same tables as scipy's ``DOP853``). A step has twelve
stages and is first-same-as-last, so it costs twelve right-hand-side evaluations.

Dense output comes in two grades, both in the stepper-neutral form of :mod:`.dense`:

* every accepted step fills the cubic Hermite interpolant of its two ends (no extra cost): label
  tracking only needs a continuous path through the step;
* :func:`dop853_dense` upgrades it to the seventh-order extension, at three more right-hand
  sides, for the steps that hold an event or an output time.

The stepper interface is that of :mod:`.dopri5` (:mod:`.registry`). All work arrays are passed
in: a step allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...codes import STATUS_NON_FINITE, STATUS_STEP_UNDERFLOW
from ..model.rhs import rhs
from .control import (
    STEP_ACCEPTED,
    STEP_REJECTED,
    all_finite,
    clip_step,
    next_step_size,
    retry_step_size,
    step_underflows,
    store_row,
)

ORDER = 8
INITIAL_STEP_ORDER = 8
RHS_PER_STEP = 12  # first same as last


def rhs_per_step(n: int) -> int:
    """Right-hand sides of an accepted step (any state size: first same as last)."""
    return RHS_PER_STEP

DENSE_ORDER = 7  # after extend_dense; every accepted step fills a cubic Hermite interpolant
RHS_PER_DENSE = 3

N_STAGES = 12
N_STAGES_EXTENDED = 16  # with f(y_new) (row 12) and the three stages of the dense output

# --- generated tables (Hairer's dop853.f, as in scipy.integrate._ivp.dop853_coefficients) ---
C = np.array([
    0.0,
    0.05260015195876773,
    0.0789002279381516,
    0.1183503419072274,
    0.2816496580927726,
    0.3333333333333333,
    0.25,
    0.3076923076923077,
    0.6512820512820513,
    0.6,
    0.8571428571428571,
    1.0,
    1.0,
    0.1,
    0.2,
    0.7777777777777778,
])
A = np.zeros((N_STAGES_EXTENDED, N_STAGES_EXTENDED))
A[1, 0] = 0.05260015195876773
A[2, 0] = 0.0197250569845379
A[2, 1] = 0.0591751709536137
A[3, 0] = 0.02958758547680685
A[3, 2] = 0.08876275643042054
A[4, 0] = 0.2413651341592667
A[4, 2] = -0.8845494793282861
A[4, 3] = 0.924834003261792
A[5, 0] = 0.037037037037037035
A[5, 3] = 0.17082860872947386
A[5, 4] = 0.12546768756682242
A[6, 0] = 0.037109375
A[6, 3] = 0.17025221101954405
A[6, 4] = 0.06021653898045596
A[6, 5] = -0.017578125
A[7, 0] = 0.03709200011850479
A[7, 3] = 0.17038392571223998
A[7, 4] = 0.10726203044637328
A[7, 5] = -0.015319437748624402
A[7, 6] = 0.008273789163814023
A[8, 0] = 0.6241109587160757
A[8, 3] = -3.3608926294469414
A[8, 4] = -0.868219346841726
A[8, 5] = 27.59209969944671
A[8, 6] = 20.154067550477894
A[8, 7] = -43.48988418106996
A[9, 0] = 0.47766253643826434
A[9, 3] = -2.4881146199716677
A[9, 4] = -0.590290826836843
A[9, 5] = 21.230051448181193
A[9, 6] = 15.279233632882423
A[9, 7] = -33.28821096898486
A[9, 8] = -0.020331201708508627
A[10, 0] = -0.9371424300859873
A[10, 3] = 5.186372428844064
A[10, 4] = 1.0914373489967295
A[10, 5] = -8.149787010746927
A[10, 6] = -18.52006565999696
A[10, 7] = 22.739487099350505
A[10, 8] = 2.4936055526796523
A[10, 9] = -3.0467644718982196
A[11, 0] = 2.273310147516538
A[11, 3] = -10.53449546673725
A[11, 4] = -2.0008720582248625
A[11, 5] = -17.9589318631188
A[11, 6] = 27.94888452941996
A[11, 7] = -2.8589982771350235
A[11, 8] = -8.87285693353063
A[11, 9] = 12.360567175794303
A[11, 10] = 0.6433927460157636
A[12, 0] = 0.054293734116568765
A[12, 5] = 4.450312892752409
A[12, 6] = 1.8915178993145003
A[12, 7] = -5.801203960010585
A[12, 8] = 0.3111643669578199
A[12, 9] = -0.1521609496625161
A[12, 10] = 0.20136540080403034
A[12, 11] = 0.04471061572777259
A[13, 0] = 0.056167502283047954
A[13, 6] = 0.25350021021662483
A[13, 7] = -0.2462390374708025
A[13, 8] = -0.12419142326381637
A[13, 9] = 0.15329179827876568
A[13, 10] = 0.00820105229563469
A[13, 11] = 0.007567897660545699
A[13, 12] = -0.008298
A[14, 0] = 0.03183464816350214
A[14, 5] = 0.028300909672366776
A[14, 6] = 0.053541988307438566
A[14, 7] = -0.05492374857139099
A[14, 10] = -0.00010834732869724932
A[14, 11] = 0.0003825710908356584
A[14, 12] = -0.00034046500868740456
A[14, 13] = 0.1413124436746325
A[15, 0] = -0.42889630158379194
A[15, 5] = -4.697621415361164
A[15, 6] = 7.683421196062599
A[15, 7] = 4.06898981839711
A[15, 8] = 0.3567271874552811
A[15, 12] = -0.0013990241651590145
A[15, 13] = 2.9475147891527724
A[15, 14] = -9.15095847217987
E3 = np.array([
    -0.18980075407240762,
    0.0,
    0.0,
    0.0,
    0.0,
    4.450312892752409,
    1.8915178993145003,
    -5.801203960010585,
    -0.4226823213237919,
    -0.1521609496625161,
    0.20136540080403034,
    0.02265179219836082,
    0.0,
])
E5 = np.array([
    0.01312004499419488,
    0.0,
    0.0,
    0.0,
    0.0,
    -1.2251564463762044,
    -0.4957589496572502,
    1.6643771824549864,
    -0.35032884874997366,
    0.3341791187130175,
    0.08192320648511571,
    -0.022355307863886294,
    0.0,
])
D = np.zeros((4, N_STAGES_EXTENDED))
D[0, 0] = -8.428938276109013
D[0, 5] = 0.5667149535193777
D[0, 6] = -3.0689499459498917
D[0, 7] = 2.38466765651207
D[0, 8] = 2.117034582445028
D[0, 9] = -0.871391583777973
D[0, 10] = 2.2404374302607883
D[0, 11] = 0.6315787787694688
D[0, 12] = -0.08899033645133331
D[0, 13] = 18.148505520854727
D[0, 14] = -9.194632392478356
D[0, 15] = -4.436036387594894
D[1, 0] = 10.427508642579134
D[1, 5] = 242.28349177525817
D[1, 6] = 165.20045171727028
D[1, 7] = -374.5467547226902
D[1, 8] = -22.113666853125306
D[1, 9] = 7.733432668472264
D[1, 10] = -30.674084731089398
D[1, 11] = -9.332130526430229
D[1, 12] = 15.697238121770845
D[1, 13] = -31.139403219565178
D[1, 14] = -9.35292435884448
D[1, 15] = 35.81684148639408
D[2, 0] = 19.985053242002433
D[2, 5] = -387.0373087493518
D[2, 6] = -189.17813819516758
D[2, 7] = 527.8081592054236
D[2, 8] = -11.57390253995963
D[2, 9] = 6.8812326946963
D[2, 10] = -1.0006050966910838
D[2, 11] = 0.7777137798053443
D[2, 12] = -2.778205752353508
D[2, 13] = -60.19669523126412
D[2, 14] = 84.32040550667716
D[2, 15] = 11.99229113618279
D[3, 0] = -25.69393346270375
D[3, 5] = -154.18974869023643
D[3, 6] = -231.5293791760455
D[3, 7] = 357.6391179106141
D[3, 8] = 93.40532418362432
D[3, 9] = -37.45832313645163
D[3, 10] = 104.0996495089623
D[3, 11] = 29.8402934266605
D[3, 12] = -43.53345659001114
D[3, 13] = 96.32455395918828
D[3, 14] = -39.17726167561544
D[3, 15] = -149.72683625798564


def _nested_to_power_basis():
    """``M`` with ``x F0 + x(1-x) F1 + x^2(1-x) F2 + ... = sum_m x^(m+1) sum_j M[m, j] F_j``.

    Hairer's extension is ``y0 + x(F0 + (1-x)(F1 + x(F2 + (1-x)(F3 + ...))))``: basis function
    ``j`` is ``x^(j//2 + 1) (1-x)^((j+1)//2)``, expanded here by the binomial theorem.
    """
    m = np.zeros((7, 7))
    for j in range(7):
        p, q = j // 2 + 1, (j + 1) // 2
        for r in range(q + 1):
            m[p + r - 1, j] += math.comb(q, r) * (-1.0) ** r
    return m


POWER_BASIS = _nested_to_power_basis()

# Step-size control, dop853.f defaults (no PI term: BETA = 0).
SAFETY = 0.9
FAC_MIN = 0.333  # the step shrinks at most by 1/FAC_MIN ...
FAC_MAX = 6.0  # ... and grows at most by FAC_MAX
EXPONENT = 1.0 / 8.0


@jit(inline="always")
def dop853_error_norm(y, y_new, k, h, rtol, atol):
    """Hairer's error norm: the 5th-order estimate, damped by the 3rd-order one for large h.

    ``err = |h| e5^2 / sqrt(n (e5^2 + 0.01 e3^2))`` with e5, e3 the RMS sums of the scaled
    estimates ``sum_j E5_j k_j`` and ``sum_j E3_j k_j``.
    """
    n = y.shape[0]
    e5 = 0.0
    e3 = 0.0
    for i in range(n):
        sc = atol + rtol * max(abs(y[i]), abs(y_new[i]))
        a5 = 0.0
        a3 = 0.0
        for j in range(N_STAGES + 1):
            a5 += E5[j] * k[j, i]
            a3 += E3[j] * k[j, i]
        e5 += (a5 / sc) ** 2
        e3 += (a3 / sc) ** 2
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt(n * (e5 + 0.01 * e3))


@jit(inline="always")
def _stage_state(y, h, k, row, out):
    """``out = y + h sum_{j<row} A[row, j] k[j]``: the state at which stage ``row`` is taken."""
    for i in range(y.shape[0]):
        acc = 0.0
        for j in range(row):
            acc += A[row, j] * k[j, i]
        out[i] = y[i] + h * acc


@jit(inline="always")
def dop853_step(model, params, ws, t, y, h, k, y_new, y_tmp, f_stage, rtol, atol):
    """One DOP853 step of size h from (t, y); returns the scaled error norm.

    Parameters
    ----------
    model, params, ws
        Model variant, parameters and workspace, passed on to :func:`..model.rhs.rhs`.
    t : float
        Time at the start of the step.
    y : float64[n]
        State at the start of the step.
    h : float
        Step size.
    k : float64[16, n]
        Stage derivatives; ``k[0]`` must hold f(y) on entry. On return rows 0-11 hold the
        stages and row 12 f(y_new); rows 13-15 are for :func:`dop853_dense`.
    y_new, y_tmp : float64[n]
        Output state and scratch.
    f_stage : float64[n]
        Each stage's derivative is evaluated here, then copied into its row of ``k``. On
        return: f(y_new).
    rtol, atol : float
    """
    for s in range(1, N_STAGES):
        _stage_state(y, h, k, s, y_tmp)
        rhs(model, t + C[s] * h, y_tmp, f_stage, params, ws)
        store_row(f_stage, k, s)
    _stage_state(y, h, k, N_STAGES, y_new)  # row 12 of A holds the 8th-order weights B
    rhs(model, t + h, y_new, f_stage, params, ws)
    store_row(f_stage, k, N_STAGES)
    return dop853_error_norm(y, y_new, k, h, rtol, atol)


@jit
def dop853_dense(model, params, ws, t, y, y_new, h, k, y_tmp, f_stage, dense):
    """Seventh-order continuous extension of an accepted step into ``dense`` (:mod:`.dense`).

    Evaluates the three extra stages (rows 13-15 of ``k``; three right-hand sides, which leave
    ``ws`` holding the last one's decomposition) and forms Hairer's ``F0 .. F6``, converted to
    the power basis. ``dense`` is float64[N_DENSE, n] with N_DENSE >= 7.
    """
    for s in range(N_STAGES + 1, N_STAGES_EXTENDED):
        _stage_state(y, h, k, s, y_tmp)
        rhs(model, t + C[s] * h, y_tmp, f_stage, params, ws)
        store_row(f_stage, k, s)
    n = y.shape[0]
    for i in range(n):
        slope = (y_new[i] - y[i]) / h
        f0 = k[0, i]
        f1 = k[N_STAGES, i]
        g0 = slope
        g1 = f0 - slope
        g2 = 2.0 * slope - (f0 + f1)
        g3 = 0.0
        g4 = 0.0
        g5 = 0.0
        g6 = 0.0
        for j in range(N_STAGES_EXTENDED):
            g3 += D[0, j] * k[j, i]
            g4 += D[1, j] * k[j, i]
            g5 += D[2, j] * k[j, i]
            g6 += D[3, j] * k[j, i]
        for m in range(7):
            dense[m, i] = (POWER_BASIS[m, 0] * g0 + POWER_BASIS[m, 1] * g1
                           + POWER_BASIS[m, 2] * g2 + POWER_BASIS[m, 3] * g3
                           + POWER_BASIS[m, 4] * g4 + POWER_BASIS[m, 5] * g5
                           + POWER_BASIS[m, 6] * g6)
        for m in range(7, dense.shape[0]):
            dense[m, i] = 0.0


@jit
def hermite_dense(h, y, y_new, k, dense):
    """Cubic Hermite interpolant of the step's ends (f(y) = ``k[0]``, f(y_new) = ``k[12]``).

    ``y(t + s h) = y + h (f0 s + (3 d - 2 f0 - f1) s^2 + (f0 + f1 - 2 d) s^3)``,
    ``d = (y_new - y) / h``, in the :mod:`.dense` form; exact at both ends, O(h^4) inside.
    """
    for i in range(y.shape[0]):
        slope = (y_new[i] - y[i]) / h
        f0 = k[0, i]
        f1 = k[N_STAGES, i]
        dense[0, i] = f0
        dense[1, i] = 3.0 * slope - 2.0 * f0 - f1
        dense[2, i] = f0 + f1 - 2.0 * slope
        for m in range(3, dense.shape[0]):
            dense[m, i] = 0.0


@jit(allocates=True)
def new_workspace(n):
    """The stepper's workspace for an n-dimensional state: ``(k, y_tmp, f_tmp, control)``.

    ``k`` float64[16, n] holds the stages (rows 13-15: the dense output's), ``y_tmp`` and
    ``f_tmp`` float64[n] are scratch, ``control`` float64[3] is
    ``(unused, rejected_last, non_finite_last)``.
    """
    return np.empty((N_STAGES_EXTENDED, n)), np.empty(n), np.empty(n), np.zeros(3)


@jit(inline="always")
def attempt(model, params, ws, sws, t, y, f, y_new, f_new, dense, t_end, h, h_max, h_fixed,
            rtol, atol, counts):
    """Try one DOP853 step of proposed size h from (t, y), with step-size control.

    Arguments and results as :func:`.dopri5.attempt`, except that an accepted step leaves the
    cubic Hermite interpolant of its ends in ``dense``: call :func:`extend_dense` to upgrade it
    where accuracy inside the step matters. The controller is Hairer's (no PI term).
    """
    k, y_tmp, _, control = sws
    h, last = clip_step(t, t_end, h, h_max)
    if step_underflows(t, h):
        return (STATUS_NON_FINITE if control[2] != 0.0 else STATUS_STEP_UNDERFLOW), h, h, last
    store_row(f, k, 0)
    err = dop853_step(model, params, ws, t, y, h, k, y_new, y_tmp, f_new, rtol, atol)
    counts[2] += RHS_PER_STEP
    finite = all_finite(y_new)
    if h_fixed > 0.0:
        if not finite:
            return STATUS_NON_FINITE, h, h, last
        counts[0] += 1
        hermite_dense(h, y, y_new, k, dense)
        return STEP_ACCEPTED, h, h_fixed, last
    if not finite or not err <= 1.0:
        counts[1] += 1
        control[1] = 1.0
        control[2] = 0.0 if finite else 1.0
        return STEP_REJECTED, h, retry_step_size(h, err, EXPONENT, SAFETY, FAC_MIN), last
    counts[0] += 1
    h_next = next_step_size(h, err, 1.0, control[1] != 0.0, EXPONENT, 0.0, SAFETY, FAC_MIN,
                            FAC_MAX)
    control[1] = 0.0
    control[2] = 0.0
    hermite_dense(h, y, y_new, k, dense)
    return STEP_ACCEPTED, h, h_next, last


@jit(inline="always")
def extend_dense(model, params, ws, sws, t, y, y_new, h, dense, counts):
    """Upgrade an accepted step's dense output to the seventh-order extension (three RHS).

    Returns True. ``ws`` is left holding the last extra stage's decomposition.
    """
    k, y_tmp, f_tmp, _ = sws
    dop853_dense(model, params, ws, t, y, y_new, h, k, y_tmp, f_tmp, dense)
    counts[2] += RHS_PER_DENSE
    return True
