# Birds 10-60 cm with flap/glide cycles and banked turns, slow pan/tilt camera.
description: "1-4 flapping birds (flap/glide, banked turns), pan-tilt camera, overcast"
objects:
  - cls: bird
    count: [1, 4]
    apparent_size_deg: [1.5, 7.0]
camera:
  rig: pan_tilt
  pitch_deg: 12
background:
  ground: grass
  trees: [3, 6]
light: overcast
