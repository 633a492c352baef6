"""Analyses of the database and its features: the descriptiveness of local features (Fig. A1)
and the congruence of parts (which parts a part's surface also fits, and the ties that allows)."""

from .congruence import part_ambiguity, part_fit_matrix, part_fit_residual, part_surface_subsets, tie_chance
from .descriptiveness import Descriptiveness, a1_shapes, descriptiveness, group_separation, run_descriptiveness
