# @package _global_
# Fig. 20: object recognition and pose error by part fitting (Algorithms 2-3), Pitcher, Teapot
# and Martini glass, 20-object edge database, 20 runs.
defaults:
  - override /db: edges20
  - override /sensor: highres
  - override /exploration: edges
  - override /estimator: parts
experiment:
  name: fig20
  title: "Fig. 20: recognition by parts, 20-object edge database"
  objects: [pitcher, teapot, martini_glass]
  n_runs: 20
  n_steps: 20
  chunk: 10
  pose_offset: 0.05
  variants:               # the paper's answer (eq. 11) and ours (the whole object's fit decides, the presses'
                          # free space, jumps to where the two best objects disagree), same runs
    - {label: parts, estimator: {name: parts}}
    - {label: "parts + verification", estimator: {name: parts, verify: true, free_lam: 0.02, disagreement_jump: true}}
  paper:
    - "80-100 % recognition in 15-20 exploration steps; pose error below 1 cm."
