"""A scorer's result (coopfdi_env.runner.score.score) against the layer-1 campaign's summary of the same runs."""

from coopfdi_env.sim.faults import ACTUATOR_FAULTS


def assert_per_class_equal(result: dict, summary: dict) -> None:
    """Each actuator fault's detection delays and isolation times are the summary's, figure for figure
    (a class the scorer has no run of has none in the summary either)."""
    for f in ACTUATOR_FAULTS:
        cell = result["per_class"].get(f)
        if cell is None:
            assert summary["detection_time_stats"][f]["n"] == 0
            continue
        assert cell["detection_delay_s"] == summary["detection_time_stats"][f]
        assert cell["isolation_time_s"] == summary["isolation_time_stats"][f]
