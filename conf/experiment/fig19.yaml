# @package _global_
# Fig. 19: part recognition (a correct part among the top five) and the share of the part
# explored, edge following and BRICPPF per region, 20-object edge database, 20 runs.
defaults:
  - override /db: edges20
  - override /sensor: highres
  - override /exploration: edges
  - override /estimator: parts
experiment:
  name: fig19
  title: "Fig. 19: part recognition by edge following and BRICPPF"
  objects: [cube_8cm, l_bracket, hex_prism, u_channel]
  n_runs: 5
  n_steps: 20
  chunk: 5
  pose_offset: 0.05
  variants:               # the paper's answer (eq. 11) and ours (the whole object's fit decides, the presses'
                          # free space, jumps to where the two best objects disagree), same runs
    - {label: parts, estimator: {name: parts}}
    - {label: "parts + verification", estimator: {name: parts, verify: true, free_lam: 0.02, disagreement_jump: true}}
  paper:
    - "About 80 % part recognition (top five) in 8 exploration steps, with 40 % of the part surface explored (20 runs)."
