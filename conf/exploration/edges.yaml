# Edge following with one 324-sensel pad (§5.1.2), widest-cone jumps once an edge is done; goes
# with estimator=parts and sensor=highres. follow: fields of tactile_jax.FollowParams.
strategy: edges
follow:
  step: 0.01              # preset displacement per step (m)
  merge_dist: 0.004       # a new edge joins a cumulative edge within this (m)
  stop_compression: 0.0025
  align_iters: 2          # plane fits per press (rotation about the pad's in-plane axes)
  free_sensels: 32        # each press's swept free space: this many random sensels ...
  free_depths: 2          # ... at this many places along the path their foam swept
finish_part: false         # true: an edge that ended before its region was recognised sends the next press
                           # to the unexplored side of the region's best part match (§5), not to a new part
