"""The benchmark runner: ``coopfdi reproduce`` and ``coopfdi sweep``.

``reproduce`` runs the paper's three simulation campaigns on each plant, seeded run by run, and
writes into its output folder:

* ``runs.jsonl``: one record per run, appended as runs finish (``--resume`` continues it);
* ``results.json``: the tables (schema below and in ``docs/results_schema.md``);
* ``report.md``: every table beside the paper's;
* PNG figures: hypothesis probabilities through fault 3, fault 7 and a virtual-bumper episode
  (the paper's Figs. 4-6), confusion heatmaps, detection-time histograms.

``results.json`` (schema ``coopfdi.reproduce/1``)::

    schema      "coopfdi.reproduce/1"
    config      ReproduceConfig as a dict: everything a number depends on
    paper       the paper's numbers (runner.paper.PAPER): layer1 (eq. 13, Table I), layer2, bumper
    plants      {plant: {
                   layer1: {detector, runs, runs_per_mode[8], false_alarms, false_alarms_healthy_runs,
                            false_alarms_before_onset, missed_detections, detected_not_isolated,
                            correct_percent, faulty_correct_percent, confusion_counts[8][8],
                            confusion_percent[8][8] (rows M0..M7, columns H0..H7, H0 = nothing isolated),
                            detection_time_s{fault: mean}, isolation_time_s{fault: mean},
                            detection_time_stats{fault: {n, mean, median, p90, max}}, isolation_time_stats,
                            detection_times_s{fault: [...]}, steps_simulated, steps_planned},
                   layer1_comparison: {detector spec: the same, for every detector run},
                   layer2: {sample_count, runs, runs_per_mode[5], false_alarms, correct_percent,
                            confusion_counts[5][5], confusion_percent[5][5] (none, sonar_offset,
                            sonar_stuck, compass_offset, compass_stuck), unclassified_percent[5],
                            unclassified_reasons, magnitude_error_percent{n, mean, median, p90, max},
                            magnitude_error_by_fault, offsets, offsets_identified,
                            offsets_within_4_percent, meetings, healthy_pair_tests,
                            healthy_pair_test_failures, pair_false_alarm_rate,
                            pair_false_alarm_rate_predicted, pair_test_failures_expected, n_sonar, n_compass,
                            measured_on (the plant the runs were made on: layer 2 does not depend on
                            the plant, so by default it runs on pymunk only), note},
                   layer2_by_sample_count: {"eq14": ..., "paper": ...},
                   bumper: {runs, runs_per_row[2], confusion_counts[2][4], confusion_percent[2][4]
                            (rows collision, fault; columns collision, fault, inconclusive, no_verdict),
                            by_scenario, confirmed_right_fault_percent, max_steps}
                           or {skipped: why} (kinematic plant)}}
    pairwise    {sample count: {sonar|compass: {n, threshold, draws, failures, measured_rate,
                 predicted_rate, measured_rate_ci95}}}
    traces      the seeded runs behind the probability figures (t_s, probabilities, ...)
    figures     {name: file name}
    execution   {workers, backend, ray_address, out, resumed_runs, new_runs, runs_wall_s, wall_s}:
                the only part that differs between equivalent runs

Determinism: run k of a campaign is seeded from (seed, campaign, k) alone
(:mod:`coopfdi_env.runner.tasks`), so results are identical for any worker count, either
backend, and after ``--resume``.
"""

from .config import CAMPAIGNS, PLANTS, Execution, ReproduceConfig
from .reproduce import Interrupted, aggregate, plan, reproduce

__all__ = ["ReproduceConfig", "Execution", "PLANTS", "CAMPAIGNS", "Interrupted", "aggregate", "plan", "reproduce"]
