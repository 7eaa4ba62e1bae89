# All three classes together; random light preset; a few foreground occluders.
description: "drones, birds and insects together, random light, occluders"
objects:
  - cls: drone
    count: [1, 2]
  - cls: bird
    count: [1, 2]
    apparent_size_deg: [1.5, 6.0]
  - cls: insect
    count: [0, 2]
    apparent_size_deg: [1.0, 3.5]
camera:
  rig: static
background:
  trees: [2, 5]
  buildings: [0, 2]
  occluders: [0, 2]
light: random
