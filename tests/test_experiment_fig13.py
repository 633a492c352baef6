"""Fig. 13 at ``scale=small``: Batch RANSAC's cases, the longest figure test, in a module of its
own so that pytest-xdist can run it on one worker while the other figures run on the other."""

import pytest

import tactile_jax as tj

from .test_experiment import composed
from .test_experiment_figures import check_figure_at_small_scale


@pytest.mark.slow
def test_fig13_at_small_scale(db45, cache_dir, tmp_path):
    """The figure's four cases are the paper's (N, R); cases a and d run end to end. Cases b and
    c differ from them only in those two sizes, and each would compile a whole-run program of its
    own (about 70 s each on two cores) for no path the other two do not take."""
    exp = tj.experiment_from_config(composed("experiment=fig13", "scale=small"))
    sizes = [(v.label, v.run.estimator, v.run.bricppf.ransac.n_triplets, v.run.bricppf.ransac.n_registrations)
             for v in exp.variants]
    assert sizes == [("case a (3,000)", "batch_ransac", 15, 200), ("case b (10,000)", "batch_ransac", 50, 200),
                     ("case c (25,000)", "batch_ransac", 50, 500), ("case d (100,000)", "batch_ransac", 100, 1000)]
    check_figure_at_small_scale("fig13", db45, cache_dir, tmp_path, select={"case a (3,000)", "case d (100,000)"})
