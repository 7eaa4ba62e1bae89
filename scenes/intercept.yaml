# Interception: one target drone seen from a moving platform (ego-motion), buildings in the background.
description: "one target drone seen from a moving platform (ego-motion)"
objects:
  - cls: drone
    count: 1
    archetypes: [tello, camera]
    apparent_size_deg: [2.0, 8.0]
    in_view_fraction: 0.9
camera:
  rig: moving
  platform_speed_mps: 2.0
background:
  trees: [2, 4]
  buildings: [1, 3]
light: day
