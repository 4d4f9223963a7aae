# Servo calibration of lab_arm (config/arms/lab_arm.yaml) for trocar-bridge; format in docs/hardware.md,
# "Calibration". pulse [us] = zero_us + direction * us_per_rad * q [rad].
#
# Nominal hobby servos: 1000 us of pulse for 180 deg of travel (us_per_rad = 1000 / pi). Every joint's
# limits of lab_arm map inside [min_us, max_us], which leave 10 us (1.8 deg) beyond each limit and stay
# inside the firmware's hard 500..2500 us; the bridge sends these limits to the firmware (config packet),
# which clamps to them too. Joints 3 and 4 are mounted reversed (direction -1). Re-measure on the real arm
# with `trocar calibrate`.
arm: lab_arm
description: "nominal: 180 deg per 1000 us, zero mid-travel or at the lower limit"
joints:
  - {name: joint1, zero_us: 1500, direction: 1,  us_per_rad: 318.3098862, min_us: 990,  max_us: 2010}  # [-90, 90] deg -> 1000..2000
  - {name: joint2, zero_us: 1000, direction: 1,  us_per_rad: 318.3098862, min_us: 990,  max_us: 1705}  # [0, 125] deg -> 1000..1694
  - {name: joint3, zero_us: 2000, direction: -1, us_per_rad: 318.3098862, min_us: 1295, max_us: 2010}  # [0, 125] deg -> 2000..1306
  - {name: joint4, zero_us: 1500, direction: -1, us_per_rad: 318.3098862, min_us: 990,  max_us: 2010}  # [-90, 90] deg -> 2000..1000
  - {name: joint5, zero_us: 1800, direction: 1,  us_per_rad: 318.3098862, min_us: 1290, max_us: 1977}  # [-90, 30] deg -> 1300..1967
  - {name: joint6, zero_us: 1000, direction: 1,  us_per_rad: 318.3098862, min_us: 990,  max_us: 2010}  # [0, 180] deg -> 1000..2000
