# The README's main mission (make demo): the paper's standalone VBS dives to 30 m, holds,
# dives to its rated 60 m, holds, and surfaces.
name: default_dive
description: dive to 30 m, hold 60 s, dive to 60 m (rated depth), hold 60 s, surface
tolerance_m: 0.5          # [m] arrival band around each goal depth
leg_timeout_s: 900.0      # [s] sim time allowed per leg before it is aborted
legs:
  - {depth_m: 30.0, hold_s: 60.0}
  - {depth_m: 60.0, hold_s: 60.0}
  - {depth_m: 0.0, hold_s: 0.0}     # surface
