# Beyond the paper: underwater with all six pads reporting contact (its §8 expects "robust
# recognition within 4-5 grasps" then), with the underwater noise and EEF error. tactile_jax.sensing.UNDERWATER6.
profile: underwater6
pads: 72
