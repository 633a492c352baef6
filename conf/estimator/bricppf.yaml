# BRICPPF (Algorithm 1) with the paper's parameters (§6.1.5); fields of tactile_jax.BRICPPFParams.
name: bricppf
n_particles: 100      # n_p
psi: 0.8              # Ψ: share of particles kept from the posterior
lam: 0.02             # λ of eq. 10
res_free: 0.04        # free-space resolution (m); d_thresh = res_free / 2 (eq. 9)
d_outlier: 0.2        # eq. 5 (m)
sigma_pos: 0.01       # motion noise per axis (m)
sigma_rot: 0.08726646259971647  # motion noise per axis (rad): 5°
icp_iter: 10          # ICP per particle (§4.4.4 "Role of ICP"), with a limit on the pose change:
icp_max_translation: 0.03
icp_max_rotation: 0.2617993877991494   # 15°
eval_contacts: 512    # contact points used for ICP and scoring
icp_contacts: 128     # ICP on the first this many of them only (a random subset, at most eval_contacts; 0: all, the paper)
ess_frac: 0.5         # adaptive tempering of the resampling weights; 0: the paper's plain draws
ransac:               # Batch RANSAC inside the filter: N · R = 3000 samples
  n_triplets: 15
  n_registrations: 200
  w_prune: 3000       # W
  # stage 3 keeps W // O rows of each of the O objects instead of the W nearest of the whole
  # index (an addition to the paper): on one pad's featureless patches underwater the global
  # top-W is a draw among thousands of equally near rows (experiments/results/diagnosis.md);
  # false: the paper's exact top-W
  prune_per_object: true
  # large databases (issue 25): > 0 keeps that quota only for the M objects nearest to each
  # triplet, W // M rows each (0: every object, W // O rows each; at 1,000 objects that is 3)
  object_shortlist: 0
  # where that shortlist is chosen: triplet (each triplet by its three points) or cloud (once per
  # step, the M objects that best explain all of the cloud's triplet points)
  shortlist_scope: triplet
  # rank each object's rows in blocks of 512 real rows, then per object, instead of one sort
  # over its padded slots (the same rows; 4x faster on a GPU, a little slower on a CPU);
  # null: on unless the backend is a CPU
  blocked_selection: null
  # a quota of at most this many rows per object (3 at 1,000 objects) is selected by as many
  # argmin passes instead of a sort (the same rows; 0: always sort; on an H100 at 1,000 objects
  # 440 instead of 190 run-steps/s, on a CPU a little slower)
  argmin_quota: 4
  # of each triplet's R registrations, this many fix one triplet point to a pruned row and draw
  # the other two from that row's whole object by distance alone (an addition to the paper; -1:
  # all R; 0: the paper's registration, every point from its pruned rows). On a smooth body the
  # true rows of all three triplet points rarely survive the pruning: at paper scale (H100) this
  # lifted Fig. 18 from 0.88 to 0.93 at step 3 and Fig. 17 from 0.87 to 1.00 at step 5
  geometric_registrations: -1
  # draw a triplet's 2nd and 3rd points from the 1st one's grasp where it can (an addition to
  # the paper: each grasp has its own wrist error, 5 mm and 1° per axis underwater, so only the
  # distances within one grasp are free of it; needs six pads; the run keeps grasp ids for it).
  # Off: on underwater6 it gave 0.85 at step 5 against 0.82 (CPU, 60 runs), within the intervals
  triplets_within_grasp: false
  # a contact's normal and FPFH from its own grasp's points only (an addition to the paper:
  # overlapping patches of two grasps lie apart by the difference of their wrist errors, about
  # the normal and feature radii underwater; the run keeps grasp ids for it). Off: on underwater6
  # it gave 0.78 at step 5 against 0.82 (CPU, 60 runs), within the intervals
  features_within_grasp: false
  # this share of the registrations (in [0, 1]) starts from the pruned rows of the objects the
  # live particles hold, the rest from every object (an addition to the paper, for large
  # databases: with the per-object quota a registration proposes the true object once in O
  # draws, so 1,000 objects starve the search; experiments/results/scale.md); 0: the paper's
  # uniform search (at 0.5 on the CPU's 999-object protocol: 0.61 against 0.78, so it stays 0)
  focus_share: 0.0
# lines 11-14 draw the new particles from the M best Batch RANSAC hypotheses by eq. 6, weighed
# as particles (eq. 6 x eq. 10), instead of from all of them by eq. 6 (an addition to the paper;
# 0: the paper's draw). At paper scale on an H100 it lifted underwater6 from 0.77 to 0.85 at
# step 5 and left Figs. 15-18 within their intervals (experiments/results/paper_scale.md)
rescore_top: 64
# each grasp's contacts shifted by that grasp's MAP wrist offset on the hypothesis before it is
# weighed, under a Gaussian prior of wrist_sigma per axis (m) against the contacts' own noise
# point_sigma (m); wrist_icp fits the offsets inside ICP too (additions to the paper; they need
# several pads per grasp: experiment=underwater6 turns wrist_correction on)
wrist_correction: false
wrist_icp: false
wrist_sigma: 0.005
point_sigma: 0.0013
# eq. 5 on the surface the stored points sample rather than on the points (each a disk of
# surfel_radius m in its tangent plane; tactile_jax.geometry.field_surfel_distance): a contact on
# the true surface then reads 0.1-0.4 mm instead of the field's 1-2 mm (an addition to the paper)
contact_surfel: false
surfel_radius: 0.001
# each step the best particle of each of the transfer_top best objects lends its pose to that
# object's transfer_k nearest objects by shape in their own frames (db.neighbours), polished by
# ICP and weighed as particles, beside the rescore_top hypotheses (an addition to the paper, for
# databases of related objects such as a catalog's variants; 0: off). Needs rescore_top > 0
transfer_top: 0
transfer_k: 8
