# The robustness study's scene (`simbench robustness`): drones and birds, measurable at a small sensor, moving
# far enough over Δ = 33 ms for latency to matter. A 30° lens puts 1.5-5° objects at ~10-32 px on a 192 px
# sensor (6.4 px/deg); speed_scale 1.6 on the nominal speeds. Measured on the study's 1x training set (27 x 3 s):
# longer box side P10/P50/P90 = 8/15/24 px; centre shift over 33.3 ms / box side P50 0.10 (drones hover), mean
# 0.22, P90 0.57 (`simbench inspect` prints both). Insects (sub-degree) stay in the mixed and insects scenes.
description: "1-2 drones and 1-2 birds, 20 deg lens, 1.6x nominal speeds, static camera, random light, occluders"
objects:
  - cls: drone
    count: [1, 2]
    apparent_size_deg: [1.5, 5.0]
    speed_scale: 1.6
  - cls: bird
    count: [1, 2]
    apparent_size_deg: [1.5, 4.5]
    speed_scale: 1.6
camera:
  rig: static
  hfov_deg: 20
background:
  trees: [2, 5]
  buildings: [0, 2]
  occluders: [0, 2]
light: random
