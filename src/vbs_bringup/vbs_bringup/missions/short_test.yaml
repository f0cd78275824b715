# A short mission for the end-to-end tests: two depth goals and a surfacing.
name: short_test
description: dive to 5 m, hold 10 s, dive to 10 m, hold 10 s, surface
tolerance_m: 0.5
leg_timeout_s: 300.0
legs:
  - {depth_m: 5.0, hold_s: 10.0}
  - {depth_m: 10.0, hold_s: 10.0}
  - {depth_m: 0.0, hold_s: 0.0}
