"""The output schema speaks one language of units (issue 20): times in 1/rate, rates in rate."""

from softparticles.study import schema

ALL_COLUMNS = (*schema.COLUMNS, *schema.RATIO_COLUMNS, *schema.REFINE_COLUMNS)


def test_every_unit_is_one_of_the_documented_ones():
    for name, _, units, _ in ALL_COLUMNS:
        assert units in schema.UNIT_NAMES, (name, units)
    for unit in schema.UNIT_NAMES:
        if unit:
            assert f"``{unit}``" in schema.__doc__, unit


def test_times_are_in_inverse_rate_and_rates_in_rate():
    units = {name: u for name, _, u, _ in ALL_COLUMNS}
    for name in ("t_stop", "settling_time", "period", "half_period", "window_start"):
        assert units[name] == "1/rate", name
    assert {units[f"L0_{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)} == {"rate"}
    assert units["log_aspect_rate"] == "rate" and units["theta_rate"] == "rad*rate"
    assert not any("time" in u for u in units.values())
