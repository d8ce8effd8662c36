# A team with the fault kinds beyond the paper (docs/faults.md): reset options in YAML.
# env.reset(seed=0, options={"scenario": "scenarios/beyond_the_paper.yml"})
# coopfdi reproduce --scenario scenarios/beyond_the_paper.yml --runs 8
description: >-
  robot_0 healthy; robot_1 a mild right-wheel slip growing over 8 s and an intermittent stuck
  sonar; robot_2 a compass offset under twice D_THc, growing over 10 s
duration_s: 40.0
faults:
  - {agent: robot_1, fault: right_wheel_slip, onset_s: 4.0, magnitude: 0.7, profile: incipient, ramp_s: 8.0}
  - {agent: robot_1, fault: sonar_stuck, onset_s: 6.0, magnitude: 1.2, profile: intermittent, on_s: 1.5, off_s: 2.5}
  - {agent: robot_2, fault: compass_offset, onset_s: 3.0, magnitude: -0.8, profile: incipient, ramp_s: 10.0}
poses:
  robot_0: [1.0, 1.0, 90.0]
