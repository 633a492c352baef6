# Underwater, only the middle finger's distal pad reports contact (§6.1.1). tactile_jax.UNDERWATER.
profile: underwater
pads: 72
