# Next-best touch (beyond the paper, issue 26): each grasp the one of largest expected information
# gain over the filter's hypotheses (tactile_jax.exploration.info_gain); BRICPPF only. Random
# grasps until the filter holds a hypothesis, and for a retry.
strategy: info_gain
tries: 3
info_gain:
  n_candidates: 16     # K candidate pad-first grasps a step: half random surface targets, half the widest cone
  n_hypotheses: 8      # M distinct hypotheses of the particles they are tried against
  plan_targets: 16     # surface targets a candidate's planner tries for a clear hand
  score_batch: 4       # candidates simulated at once (memory grows with score_batch x n_hypotheses)
  d_contact: 0.005     # eq. 5's threshold (m) for a predicted contact (the sensor's scale)
  d_free: 0.005        # eq. 9's threshold (m) for a predicted untouched pad's sensel
  scale: 1.0           # weight of the predicted log-likelihood
  tol_pos: 0.003       # particles within this (m) and tol_rot (rad) of each other are one hypothesis
  tol_rot: 0.1
  contact_bonus: 0.0  # nats per expected contact added to the gain (0: the pure gain)
  anchored: 0          # of the random candidates, how many aim near the contact cloud (at anchor_distance)
  anchor_distance: 0.02   # m from the cloud's nearest point, for the anchored candidates
