# Batch RANSAC database matching alone (§4.3.2). case: a-d of Fig. 13, (N, R) = (15, 200),
# (50, 200), (50, 500), (100, 1000); null to set ransac.n_triplets / n_registrations yourself.
name: batch_ransac
case: a
ransac:
  w_prune: 3000       # W
  d_outlier: 0.2      # eq. 5 (m)
