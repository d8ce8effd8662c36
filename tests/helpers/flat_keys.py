"""FlatInfo's info keys by the layer they come from (the table in coopfdi_env.wrappers.flat_info), as the tests pin them."""

CONTINUOUS = {
    "continuous_probabilities",
    "continuous_detected",
    "continuous_isolated",
    "continuous_probe",
    "continuous_virtual_bumper",
    "continuous_rate_dropped",
    "continuous_withdrawn",
    "continuous_withdrawn_reason",
}
COOPERATIVE = {
    f"cooperative_{s}_{k}"
    for s in ("sonar", "compass")
    for k in ("status", "kind", "magnitude", "magnitude_max", "magnitude_valid", "magnitude_max_valid")
}
OPTIONS = {"action_mask", "options_steps"}
