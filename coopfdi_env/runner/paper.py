"""The paper's own numbers (Carrasco, Nunez, Cipriano), for the tables beside ours (the README, *Reproducing the paper*)."""

from __future__ import annotations

from coopfdi_env.sim.faults import ACTUATOR_FAULTS

__all__ = ["PAPER"]

# Eq. 13: rows the true mode M0..M7, columns the isolated hypothesis H0..H7, percent.
_CONFUSION_L1 = [
    [100, 0, 0, 0, 0, 0, 0, 0],
    [0, 100, 0, 0, 0, 0, 0, 0],
    [0, 0, 100, 0, 0, 0, 0, 0],
    [0, 0, 0, 98.1, 0, 0, 1.9, 0],
    [0, 0, 0, 0, 97.6, 0, 0, 2.4],
    [0, 0, 0, 0, 0, 100, 0, 0],
    [0, 0, 0, 0, 0, 0, 100, 0],
    [0, 0, 0, 0, 0, 0, 0, 100],
]

PAPER = {
    "source": "Carrasco, Nunez, Cipriano: Fault detection and isolation in cooperative mobile robots using "
    "multilayer architecture and dynamic observers",
    "layer1": {
        "section": "3.3, eq. 13, Table I",
        "runs": 1000,
        "dt_s": 0.1,
        "false_alarms": 0,
        "correct_percent": 99.6,
        "confusion_percent": _CONFUSION_L1,
        "detection_time_s": dict(zip(ACTUATOR_FAULTS, [1.1, 1.3, 0.7, 0.6, 0.7, 0.3, 0.3])),
        "isolation_time_s": dict(zip(ACTUATOR_FAULTS, [1.1, 1.3, 0.8, 0.8, 0.7, 0.3, 0.3])),
        "p_detect": 0.01,
        "detect_steps": 3,
        "p_isolate": 0.99,
    },
    "layer2": {
        "section": "4.2 (simulation), 5 (experiment)",
        "runs": 1000,
        "false_alarms": 0,
        "confusion_percent": [[100 if r == c else 0 for c in range(5)] for r in range(5)],
        "magnitude_error_percent_simulation": 4.0,
        "magnitude_error_percent_experiment": 5.0,
        "p_n": 0.9999,
        "pair_false_alarm_rate": 1e-4,
        "n_compass": 2,
        "n_sonar": 3,
        "sigma_compass_deg": 0.15,
        "sigma_sonar_m": 0.02,
        "threshold_compass_deg": 0.5,
        "threshold_sonar_m": 0.05,
    },
    "bumper": {
        "section": "3.4, Fig. 6",
        "note": "no campaign in the paper: one experiment (Fig. 6), a wall collision of the right wheel "
        "dismissed by the virtual bumper",
    },
}
