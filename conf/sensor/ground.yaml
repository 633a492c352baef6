# In air, all six pads report contact (§6.1.2). tactile_jax.GROUND.
profile: ground
pads: 72            # sensels per pad: 72 (4 mm pitch) or 324 (the high-resolution pad)
