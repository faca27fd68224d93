"""The output schema of a study: columns, their types, units and descriptions, and labels.

A part file holds the case columns (:data:`CASE_COLUMNS`, what was asked, and the
:data:`RATIO_COLUMNS` of the ratio axes a study gives) followed by the summary columns
(:data:`SUMMARY_COLUMNS`, what the batch kernel found) and, for a ``refine`` study,
:data:`REFINE_COLUMNS`. Every column is int64, float64, bool or string (NaN, not
null, for undefined floats) and carries ``units`` and ``description`` metadata.

Units (:data:`UNIT_NAMES`): ``1`` dimensionless, ``deg`` and ``rad`` angles, none (``""``)
for labels and counts. Time is measured in units of ``1/rate``, where *rate* is the flow's
rate: the shear rate gamma-dot of simple shear, the extension rate of an extensional flow
(every named flow is at unit rate; an explicit velocity gradient sets its own scale). So
times (``t_stop``, ``period``, ...) are in ``1/rate`` and rates (``L0_ij``,
``log_aspect_rate``) in ``rate``, ``rad*rate`` for ``theta_rate``; ``G = mu_f rate / eta_s``
uses the same rate.

Schema versions (:data:`SCHEMA_VERSION`, in every part and the manifest): 1, the seed's
elastic particle; 2 adds the particle's constitution after ``G`` (:data:`ADDED_COLUMNS`:
``viscosity_ratio``, ``material``, ``Jm``) and reports ``tau_*_final`` as the elastic stress
(identical for the neo-Hookean material). A dataset of version 1 is read with its own columns
(:func:`columns_of` with ``version=1``), and :func:`softparticles.study.load` adds the new ones
with the value every one of its cases had (:data:`LEGACY_VALUES`: an elastic neo-Hookean
particle). Version 2 also names the flow protocol's columns (:data:`PROTOCOL_CASE_COLUMNS`,
:data:`PROTOCOL_SUMMARY_COLUMNS`), which only a time-dependent study has: every dataset of
version 1 is of a steady study, whose columns are unchanged.
"""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa

from ..codes import REGIME_LABELS, STATUS_LABELS, STEPPER_LABELS

#: Every unit a column may have (see the module docstring).
UNIT_NAMES = ("", "1", "deg", "rad", "1/rate", "rate", "rad*rate")
#: Version of the part-file layout, stored in every part and the manifest.
SCHEMA_VERSION = 2

#: Input columns a case table must have (one row per case), with units.
CASE_COLUMNS = (
    ("case_id", "int64", "", "stable index of the case in the study"),
    ("G", "float64", "1", "viscous/elastic stress ratio mu_f rate / eta_s, eq. (2.13)"),
    ("viscosity_ratio", "float64", "1",
     "Kelvin-Voigt viscosity ratio kappa: particle viscosity / fluid viscosity (0: elastic)"),
    ("material", "string", "", "constitutive law: neo_hookean or gent (study.material)"),
    ("Jm", "float64", "1",
     "Gent extensibility, the limit of I1 - 3 (inf: no limit, the neo-Hookean solid)"),
    ("aspect_b", "float64", "1", "initial b/a (stress-free reference shape)"),
    ("aspect_c", "float64", "1", "initial c/a (NaN in 2-D)"),
    ("theta0_deg", "float64", "deg", "initial azimuth of axis a in the x1-x2 plane"),
    ("phi0_deg", "float64", "deg", "initial elevation of axis a towards x3 (3-D)"),
    ("psi0_deg", "float64", "deg", "initial roll of b, c about a (3-D)"),
    ("flow", "string", "", "flow name, or 'matrix' for an explicit velocity gradient"),
    ("lam", "float64", "1", "flow-type parameter of 'mixed' (NaN otherwise)"),
    *((f"L0_{i}{j}", "float64", "rate", f"velocity gradient du_{i}/dx_{j}")
      for i in (1, 2, 3) for j in (1, 2, 3)),
)

#: Summary columns added by :func:`evaluate_chunk`, with units and meaning.
SUMMARY_COLUMNS = (
    ("status", "string", "", f"solver status: {', '.join(STATUS_LABELS)}"),
    ("regime", "string", "", ", ".join(REGIME_LABELS[:REGIME_LABELS.index("failed") + 1])),
    ("t_stop", "float64", "1/rate", "time the integration stopped (early or at t_end)"),
    ("early_stop", "bool", "", "stopped before t_end because the regime was settled"),
    ("settling_time", "float64", "1/rate",
     "steady: time from which the state stayed steady; periodic: time of the first counted "
     "event; NaN otherwise"),
    ("period", "float64", "1/rate",
     "tumbling: full turn (2 x half_period, comparable with Jeffery's 2 pi (r + 1/r)); "
     "trembling: oscillation period of theta; NaN otherwise"),
    ("half_period", "float64", "1/rate", "tumbling: mean time between half-turn events"),
    ("n_half_turns", "int64", "", "half-turn events (theta crossing -pi/2 - k pi) after transient"),
    ("n_oscillations", "int64", "", "maxima of theta counted after the transient"),
    ("theta_mean", "float64", "rad", "mean of unwrapped theta over the analysis window"),
    ("theta_amp", "float64", "rad", "half the peak-to-peak range of theta over the window"),
    ("omega1_mean", "float64", "1", "mean b/a over the window"),
    ("omega1_amp", "float64", "1", "half peak-to-peak of b/a over the window"),
    ("omega2_mean", "float64", "1", "mean c/a over the window (NaN in 2-D)"),
    ("omega2_amp", "float64", "1", "half peak-to-peak of c/a over the window (NaN in 2-D)"),
    ("mu_int_mean", "float64", "1", "window average of the intrinsic viscosity, (4.18)/(5.6)"),
    ("N1_mean", "float64", "1", "window average of the first normal stress difference (5.7)"),
    ("N2_mean", "float64", "1", "window average of the second normal stress difference (5.7)"),
    ("window_start", "float64", "1/rate", "start of the analysis window"),
    ("theta_rate", "float64", "rad*rate", "mean d theta/dt over the window (< 0: tumbling)"),
    ("log_aspect_rate", "float64", "rate", "mean d ln(a_max/a_min)/dt over the window"),
    ("aspect_max", "float64", "1", "largest a_max/a_min reached"),
    ("steady_residual", "float64", "1", "final max |dy/dt| / (1 + |y|) of the state"),
    ("amp_ratio", "float64", "1", "last/previous theta oscillation amplitude (damping test)"),
    ("mu_int_final", "float64", "1", "intrinsic viscosity at t_stop"),
    ("N1_final", "float64", "1", "N1 at t_stop"),
    ("N2_final", "float64", "1", "N2 at t_stop (NaN in 2-D)"),
    ("omega1_final", "float64", "1", "b/a at t_stop"),
    ("omega2_final", "float64", "1", "c/a at t_stop"),
    ("theta_final", "float64", "rad", "azimuth of axis a at t_stop (unwrapped)"),
    ("phi_final", "float64", "rad", "elevation of axis a at t_stop"),
    ("psi_final", "float64", "rad", "roll of b, c about a at t_stop"),
    ("tau_aa_final", "float64", "1",
     "elastic extra stress tau_aa in the particle axes at t_stop"),
    ("tau_bb_final", "float64", "1", "tau_bb in the particle axes at t_stop"),
    ("tau_cc_final", "float64", "1", "tau_cc in the particle axes at t_stop (NaN in 2-D)"),
    ("tau_ab_final", "float64", "1", "tau_ab in the particle axes at t_stop"),
    ("tau_ac_final", "float64", "1", "tau_ac in the particle axes at t_stop (NaN in 2-D)"),
    ("tau_bc_final", "float64", "1", "tau_bc in the particle axes at t_stop (NaN in 2-D)"),
    ("n_steps", "int64", "", "accepted steps"),
    ("n_rejected", "int64", "", "rejected steps"),
    ("n_rhs", "int64", "", "right-hand-side evaluations"),
    ("stepper", "string", "", "dop853, dopri5 or rodas4 (integration.method, stiff_below_G)"),
)

#: The case columns of each flow protocol beyond :data:`CASE_COLUMNS` (the flow's time
#: dependence ``L0(t) = g(t) L_hat``, ``L_hat`` in the ``L0_ij`` columns), with units; they
#: follow the ratio columns. A steady study has none (and no ``protocol`` column).
PROTOCOL_CASE_COLUMNS = {
    "steady": (),
    "oscillatory": (
        ("protocol", "string", "", "flow protocol: g(t) = cos(omega t)"),
        ("omega", "float64", "rate",
         "angular frequency of g = cos(omega t), in units of the rate amplitude"),
        ("strain_amplitude", "float64", "1", "strain amplitude gamma_0 = 1/omega"),
        ("De", "float64", "1", "Deborah number omega G (frequency x relaxation time)"),
    ),
    "cessation": (
        ("protocol", "string", "", "flow protocol: g = 1 until t_off, then 0"),
        ("t_off", "float64", "1/rate", "time the flow stops (g = 1 before, 0 from then on)"),
    ),
}
#: Summary columns of the oscillatory protocol (:mod:`.kernels.analysis.oscillatory`): the
#: last complete cycle of the response; intrinsic quantities are per volume fraction.
OSCILLATORY_SUMMARY_COLUMNS = (
    ("status", "string", "", f"solver status: {', '.join(STATUS_LABELS)}"),
    ("regime", "string", "", "periodic, stretching, undetermined, failed"),
    ("t_stop", "float64", "1/rate", "time the integration stopped (early or at t_end)"),
    ("early_stop", "bool", "", "stopped because the response was periodic"),
    ("settling_time", "float64", "1/rate",
     "end of the first cycle that passed the periodicity test after the transient; NaN if none"),
    ("n_cycles", "int64", "", "complete cycles integrated"),
    ("periodic_error", "float64", "1",
     "estimated distance of the state from the periodic response at the end of the last cycle "
     "(scaled max norm, d_c / (1 - r) from the last two cycle-to-cycle differences)"),
    ("eta_prime", "float64", "1",
     "intrinsic dynamic viscosity eta': first harmonic of Xi_12 in phase with the rate, over "
     "the rate amplitude"),
    ("eta_double_prime", "float64", "1",
     "intrinsic eta'': first harmonic of Xi_12 in phase with the strain, over the rate amplitude"),
    ("G_prime", "float64", "1", "intrinsic storage modulus G' = omega eta''"),
    ("G_double_prime", "float64", "1", "intrinsic loss modulus G'' = omega eta'"),
    ("I3_I1", "float64", "1", "third over first harmonic amplitude of Xi_12"),
    ("N1_mean", "float64", "1", "cycle mean of the first normal stress difference"),
    ("N1_h2", "float64", "1", "amplitude of the second harmonic of N1"),
    ("N2_mean", "float64", "1", "cycle mean of N2 (NaN in 2-D)"),
    ("D_min", "float64", "1",
     "smallest deformation (a_max - a_min)/(a_max + a_min) over the cycle"),
    ("D_max", "float64", "1", "largest deformation over the cycle"),
    ("theta_min", "float64", "rad",
     "smallest azimuth of the longest axis in the x1-x2 plane over the cycle (unwrapped)"),
    ("theta_max", "float64", "rad", "largest azimuth of the longest axis over the cycle"),
    ("aspect_max", "float64", "1", "largest a_max/a_min reached"),
    ("n_steps", "int64", "", "accepted steps"),
    ("n_rejected", "int64", "", "rejected steps"),
    ("n_rhs", "int64", "", "right-hand-side evaluations"),
    ("stepper", "string", "", "dop853, dopri5 or rodas4 (integration.method, stiff_below_G)"),
)
#: Summary columns of the cessation protocol (:mod:`.kernels.analysis.recovery`). The strain
#: is the Taylor deformation of the principal stretches of B = I + G tau (the deformation from
#: the rest shape, in any orientation; D itself for an initially round particle).
CESSATION_SUMMARY_COLUMNS = (
    ("status", "string", "", f"solver status: {', '.join(STATUS_LABELS)}"),
    ("regime", "string", "", "recovered, stretching, undetermined, failed"),
    ("t_stop", "float64", "1/rate", "time the integration stopped (early or at t_end)"),
    ("early_stop", "bool", "", "stopped because the particle had recovered (rest_tol)"),
    ("D_off", "float64", "1", "deformation (a_max - a_min)/(a_max + a_min) at t_off"),
    ("strain_off", "float64", "1", "deformation from the rest shape at t_off"),
    ("theta_off", "float64", "rad",
     "azimuth of the longest axis in the x1-x2 plane at t_off (NaN for a round shape)"),
    ("recovery_time", "float64", "1/rate",
     "time after t_off at which the strain fell to 1/e of its value at t_off"),
    ("D_final", "float64", "1", "residual deformation of the shape at t_stop"),
    ("strain_final", "float64", "1", "residual deformation from the rest shape at t_stop"),
    ("theta_final", "float64", "rad", "azimuth of the longest axis at t_stop (NaN if round)"),
    ("aspect_final", "float64", "1", "a_max/a_min at t_stop"),
    ("aspect_max", "float64", "1", "largest a_max/a_min reached"),
    ("n_steps", "int64", "", "accepted steps"),
    ("n_rejected", "int64", "", "rejected steps"),
    ("n_rhs", "int64", "", "right-hand-side evaluations"),
    ("stepper", "string", "", "dop853, dopri5 or rodas4 (integration.method, stiff_below_G)"),
)
#: Summary columns by protocol.
PROTOCOL_SUMMARY_COLUMNS = {"steady": SUMMARY_COLUMNS,
                            "oscillatory": OSCILLATORY_SUMMARY_COLUMNS,
                            "cessation": CESSATION_SUMMARY_COLUMNS}
#: Case columns of a study that gives an axis as a ratio >= 1 (``parameters.a_over_b``), after
#: :data:`CASE_COLUMNS`; ``aspect_b`` / ``aspect_c`` then hold their reciprocals.
RATIO_COLUMNS = (
    ("a_over_b", "float64", "1", "initial a/b (>= 1), as given; aspect_b = 1/a_over_b"),
    ("a_over_c", "float64", "1", "initial a/c (>= 1), as given; aspect_c = 1/a_over_c"),
)

#: Extra columns of a refine study's rows (the k coordinate only with three refined axes).
REFINE_COLUMNS = (
    ("refine_level", "int64", "",
     "refinement level at which the node was evaluated (0 = coarse grid)"),
    ("refine_i", "int64", "", "node index along sampling.axes[0] on the finest lattice"),
    ("refine_j", "int64", "", "node index along sampling.axes[1] on the finest lattice"),
    ("refine_k", "int64", "", "node index along sampling.axes[2] on the finest lattice"),
)
COORDINATE_COLUMNS = tuple(name for name, *_ in REFINE_COLUMNS[1:])

#: Case columns added in schema version 2 (the particle's constitution) ...
ADDED_COLUMNS = {2: ("viscosity_ratio", "material", "Jm")}
#: ... and the value they have for every case of a dataset written before them.
LEGACY_VALUES = {"viscosity_ratio": 0.0, "material": "neo_hookean", "Jm": math.inf}

CASE_NAMES = tuple(name for name, *_ in CASE_COLUMNS)
COLUMNS = (*CASE_COLUMNS, *SUMMARY_COLUMNS)
ARROW_TYPES = {"int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_(),
               "string": pa.string()}
NUMPY_TYPES = {"int64": np.int64, "float64": np.float64, "bool": np.bool_}


def arrow_schema(columns) -> pa.Schema:
    """Arrow schema of column definitions ``(name, dtype, units, description)``."""
    return pa.schema([
        pa.field(name, ARROW_TYPES[dtype], metadata={"units": units, "description": text})
        for name, dtype, units, text in columns
    ])


#: The Arrow schema of every part file (without the per-part key-value metadata).
SCHEMA = arrow_schema(COLUMNS)
_ALL_COLUMNS = (*RATIO_COLUMNS, *(c for cs in PROTOCOL_CASE_COLUMNS.values() for c in cs),
                *(c for cs in PROTOCOL_SUMMARY_COLUMNS.values() for c in cs), *COLUMNS,
                *REFINE_COLUMNS)
UNITS = {name: units for name, _, units, _ in _ALL_COLUMNS}
DESCRIPTIONS = {name: description for name, _, _, description in _ALL_COLUMNS}


def is_refine(spec: dict) -> bool:
    """Whether a validated spec is an adaptive refinement (``sampling.method = "refine"``)."""
    return spec["sampling"]["method"] == "refine"


def refine_columns(spec: dict) -> tuple:
    """The :data:`REFINE_COLUMNS` of a refine spec (one coordinate per refined axis)."""
    return REFINE_COLUMNS[:1 + len(spec["sampling"]["axes"])]


def ratio_columns_of(spec: dict) -> tuple:
    """The :data:`RATIO_COLUMNS` of the ratio axes a spec gives."""
    return tuple(column for column in RATIO_COLUMNS if column[0] in spec["parameters"])


def protocol_of(spec: dict) -> str:
    """The flow protocol of a validated spec (``parameters.protocol``; steady when absent)."""
    return spec["parameters"].get("protocol", "steady")


def missing_columns(version: int) -> tuple[str, ...]:
    """The case columns that parts of schema ``version`` lack (added in later versions)."""
    return tuple(name for added, names in sorted(ADDED_COLUMNS.items()) if added > version
                 for name in names)


def _without(columns, version: int) -> tuple:
    missing = missing_columns(version)
    return tuple(column for column in columns if column[0] not in missing)


def case_columns_of(spec: dict, version: int = SCHEMA_VERSION) -> tuple:
    """Case column definitions of a study: :data:`CASE_COLUMNS`, its ratio and protocol columns.

    ``version``: the schema version of the parts (an older one lacks the columns added since).
    """
    return _without((*CASE_COLUMNS, *ratio_columns_of(spec),
                     *PROTOCOL_CASE_COLUMNS[protocol_of(spec)]), version)


def columns_of(spec: dict, version: int = SCHEMA_VERSION) -> tuple:
    """Column definitions of a study's parts: :data:`COLUMNS`, or with its extra columns.

    The ratio and protocol columns follow the case columns, the protocol's summary columns
    (:data:`PROTOCOL_SUMMARY_COLUMNS`) replace :data:`SUMMARY_COLUMNS`, the refine columns
    follow them. ``version``: the schema version of the parts (an older one lacks the columns
    added since; every dataset of version 1 is of a steady study).
    """
    protocol = protocol_of(spec)
    extra = (*ratio_columns_of(spec), *PROTOCOL_CASE_COLUMNS[protocol])
    refine = refine_columns(spec) if is_refine(spec) else ()
    if not extra and not refine and protocol == "steady" and version == SCHEMA_VERSION:
        return COLUMNS
    return _without((*CASE_COLUMNS, *extra, *PROTOCOL_SUMMARY_COLUMNS[protocol], *refine),
                    version)


def schema_of(spec: dict, version: int = SCHEMA_VERSION) -> pa.Schema:
    """Arrow schema of a study's parts: :data:`SCHEMA`, or with its extra columns."""
    columns = columns_of(spec, version)
    return SCHEMA if columns is COLUMNS else arrow_schema(columns)


__all__ = ["ADDED_COLUMNS", "CASE_COLUMNS", "CESSATION_SUMMARY_COLUMNS", "COLUMNS",
           "DESCRIPTIONS", "LEGACY_VALUES", "OSCILLATORY_SUMMARY_COLUMNS",
           "PROTOCOL_CASE_COLUMNS", "PROTOCOL_SUMMARY_COLUMNS", "RATIO_COLUMNS", "REFINE_COLUMNS",
           "REGIME_LABELS", "SCHEMA", "SCHEMA_VERSION", "STATUS_LABELS", "STEPPER_LABELS",
           "SUMMARY_COLUMNS", "UNITS", "case_columns_of", "columns_of", "missing_columns",
           "protocol_of", "schema_of"]
