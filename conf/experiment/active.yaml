# @package _global_
# Next-best touch (beyond the paper, issue 26): BRICPPF with random grasps, the widest cone and
# the grasp of largest expected information gain, on Fig. 17's protocol (ground, 45 objects;
# Fig. 15's with sensor=underwater experiment.objects=[cuboid,nut,sphere] experiment.n_steps=40).
defaults:
  - override /db: paper45
  - override /sensor: ground
  - override /exploration: random
  - override /estimator: bricppf
experiment:
  name: active
  title: "Next-best touch: BRICPPF, random vs cone vs expected information gain"
  objects: [pitcher, nut, sphere]
  n_runs: 20
  n_steps: 20
  chunk: 20
  pose_offset: 0.05
  variants:
    - {label: random, exploration: {strategy: random}}
    - {label: cone, exploration: {strategy: cone}}
    - label: info_gain
      exploration:
        strategy: info_gain
        info_gain: {n_candidates: 16, n_hypotheses: 8, plan_targets: 16, score_batch: 4, d_contact: 0.005,
                    d_free: 0.005, scale: 1.0, tol_pos: 0.003, tol_rot: 0.1}
  paper:
    - "Fig. 17 (ground, 45 objects, random grasps): 80-100 % recognition after 5-7 exploration steps."
    - "Issue 26's target: info_gain reaches 0.9 in at most half the steps of random grasps."
