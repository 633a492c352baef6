"""Analyses of the database and its features: the descriptiveness of local features (Fig. A1)
and the congruence of parts (which parts a part's surface also fits, the ties that allows, the
congruence classes and the distinctiveness that recognition by parts can weigh by)."""

from .congruence import (class_placements, congruent_classes, distinctiveness, load_part_fit,
                         load_part_statistics, part_ambiguity, part_fit, part_fit_matrix, part_fit_residual,
                         part_surface_subsets, tie_chance, with_part_statistics)
from .descriptiveness import Descriptiveness, a1_shapes, descriptiveness, group_separation, run_descriptiveness
