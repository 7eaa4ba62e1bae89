# Quadrotors of all three archetypes (whoop ~9 cm, Tello class ~20 cm, camera drone ~35 cm) over a field.
description: "1-3 procedural quadrotors (hover-dash-turn) over grass with trees, static camera"
objects:
  - cls: drone
    count: [1, 3]
    apparent_size_deg: [1.5, 8.0]
camera:
  rig: static
background:
  ground: grass
  trees: [2, 5]
  vegetation: [10, 20]
light: day
