# The report's experiment (report.yaml: lab_arm, the report's start, ring and runs) with a breathing
# incision: the ring centre moves 5 mm along the base z axis at 0.25 Hz,
# centre = C + 0.5 cm sin(2π 0.25 Hz t) z. trocar-planner publishes it on TROCAR_INCISION at its loop
# rate (50 Hz) with the velocity as feed-forward, starting when the first RCM step starts (after the
# approach, which targets the still centre C). Without `steps:` the default runs: approach, then each
# run followed by a return (with a moving incision the return is the retrace under RCM only).
name: breathing
arm: ../arms/lab_arm.yaml          # relative to this file
units: {length: cm, angle: deg}
start: [5, 75, 20, 45, -30, 45]
incision:
  center: [14.44, -10.653, 15.187]
  rotation:                # rows; columns n_c, s_c, a_c (see report.yaml)
    - [-0.439385042, 0.642787610, 0.627506872]
    - [0.368687826, 0.766044443, -0.526540785]
    - [-0.819152044, 0.000000000, -0.573576436]
  radius: 4.5
  tube_radius: 0.1
  motion: {amplitude: 0.5, frequency: 0.25, direction: [0, 0, 1]}   # 5 mm at 0.25 Hz along base z
approach:
  standoff: 4.0            # [cm]
  clearance_margin: 0.5    # [cm]
runs:
  - {v_u: [1, 0, 0, 0], duration: 3}
  - {v_u: [1, 0.1, 0, 0], duration: 3}
  - {v_u: [1, 0, 0.1, 0], duration: 3}
  - {v_u: [1, 0, 0, 0.1], duration: 3}
