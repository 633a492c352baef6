# Recognition by parts (§5.3): BRICPPF per region against the part database, part match
# evaluation and part fitting (Algorithms 2-3). Fields of tactile_jax.PartRecognitionParams.
name: parts
n_regions: 4              # region slots (the largest cumulative edges)
region_radius: 0.015      # contact points this close to an edge form its region (m)
top_k: 5                  # Fig. 19 counts a correct part among the top five
part_memory: true         # rank parts (and give part fitting its matches) by each part's best pose so far
verify: false             # true: the whole object's eq. 6 fit over all contacts picks among the poses the parts propose (not the paper)
free_lam: 0.0             # the verification's free space: λ per swept free point deep inside a hypothesis (0: contacts alone)
free_margin: 0.01         # ... deeper than this inside its surface (m)
context_share: 0.5        # with verify, Fig. 19 ranks a verified object's part the region's when this share of its contacts lie on it
object_proposals: 8       # with verify, whole-object Batch RANSAC on the run's cloud proposes the best pose of this many objects (0: the parts alone)
disagreement_jump: false  # with verify, jumps go where the two best verified objects disagree most (not the answer's least explored part)
bricppf:                  # BRICPPF per region, paper parameters
  n_particles: 100
  psi: 0.8
  icp_contacts: 0         # ICP on every evaluation contact (the subset is measured on whole objects only)
  ransac:                 # the per-object quota, and the paper's registration: the geometric
    prune_per_object: true  # registrations of whole-object BRICPPF are not measured on parts
    geometric_registrations: 0
fitting:                  # §6.2.3: N = 100, t = 50, R = 100, Q = 50; K = 100
  n_init: 100
  t_matches: 50
  n_rounds: 100
  q_tries: 50
  k_tries: 100
  overlap_frac: 0.3       # part match evaluation (§5.3)
  quality_index: -0.000625  # and eq. 7 above this: points 5 mm from the part on average
  match_temperature: 1.0    # match weights ∝ exp(eq. 7 / τ); 1 is eq. 7 as printed, 2e-4 a Gaussian of σ = 2 mm
  balance: 0.0              # β: Algorithm 2-3 draw matches ∝ W · π^β, π uniform over objects (1: by evidence, not part count)
  distinct_weight: 0.0      # γ: eq. 11 weighs a match by W · e_p^γ, e_p = 1 / objects sharing the part (0: the paper)
