# The robustness study's scene (`simbench robustness`): drones and birds, measurable at a small sensor, moving
# far enough over Δ = 33 ms for latency to matter. A 20° lens puts 1.5-5° objects at ~14-48 px on a 192 px
# sensor (9.6 px/deg); speed_scale 1.6 on the nominal speeds. Measured on the study's 1x training set (27 x 3 s):
# longer box side P10/P50/P90 = 14/25/37 px (1 % under 8 px); centre shift over 33.3 ms / box side P50 0.06
# (drones hover), P90 0.40; at 4x 0.10 / 1.00 (`simbench inspect` prints both). The lens was chosen at equal
# compute against a 30° lens (boxes 8/15/24 px): zero-delay validation sAP 28.5 vs 14.1 after 800 steps
# (results/robustness/recipe/size). Insects (sub-degree) stay in the mixed and insects scenes.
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
