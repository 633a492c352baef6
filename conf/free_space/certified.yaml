# @package _global_
# Free space that proves what it says (issue 23; experiments/results/diagnosis.md):
#   python -m experiments.run experiment=fig16 free_space=certified
# - the fingers' closing sweeps, as in the paper, and not the approach (fusion.approach_free): a
#   pad-first grasp approaches only 1.3 cm, often from a start where the hand's boxes already
#   touch the object, so it adds almost nothing (diagnosis.md);
# - each free cell keeps its clearance (its certified distance to anything not swept), which
#   becomes eq. 9's threshold of its free point: the true object pays no free-space error;
# - PC_free is every free 1 cm cell (res_free = occ_res) instead of wholly free 4 cm cubes, with
#   λ scaled by (1/4)³ so that a volume of free space weighs what it weighs in the paper;
# - a free point more than 1 cm inside a hypothesis's object pays eq. 9's full penalty.
fusion:
  free_clearance: true
estimator:
  res_free: 0.01
  lam: 0.0003125        # 0.02 · (0.01 / 0.04)³
  free_inside: true
  inside_margin: 0.01
