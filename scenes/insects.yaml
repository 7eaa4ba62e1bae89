# Insects 1-3 cm close to the camera: fast erratic flight and wing-beat flicker; hand-held camera.
description: "2-5 insects close to a hand-held camera"
objects:
  - cls: insect
    count: [2, 5]
    apparent_size_deg: [1.0, 4.0]
camera:
  rig: handheld
  pitch_deg: 2
background:
  ground: grass
  vegetation: [20, 35]
  trees: [1, 3]
light: day
