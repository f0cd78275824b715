# The hardware-in-the-loop end-to-end test's mission (tests/test_hil_e2e.py): it runs in
# real time through the compiled firmware in simavr, so it is as short as a mission with a
# dive, a hold and a surfacing can be.
name: hil_short
description: dive to 2 m, hold 3 s, surface, hold 2 s
tolerance_m: 0.5          # [m] arrival band around each goal depth (~2.6 ADC counts, eq. 8-11)
leg_timeout_s: 120.0      # [s] time allowed per leg before it is aborted
legs:
  - {depth_m: 2.0, hold_s: 3.0}
  - {depth_m: 0.0, hold_s: 2.0}     # surface, held so the ground truth is there too
