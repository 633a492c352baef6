"""Fig. 13 at ``scale=small``: four Batch RANSAC cases, the longest figure test, in a module of its
own so that pytest-xdist (``--dist loadfile``) can run it on one worker while the other figures run
on the other."""

import pytest

from .test_experiment_figures import check_figure_at_small_scale


@pytest.mark.slow
def test_fig13_at_small_scale(db45, cache_dir, tmp_path):
    check_figure_at_small_scale("fig13", db45, cache_dir, tmp_path)
