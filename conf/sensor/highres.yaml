# The 324-sensel pad of the simulation experiments (§3), in air.
profile: ground
pads: 324
