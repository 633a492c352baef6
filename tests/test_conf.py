"""The hydra config files are valid against the library's parameter objects."""

import dataclasses
from pathlib import Path

import pytest
from omegaconf import OmegaConf

import tactile_jax as tj

CONF = Path(__file__).resolve().parents[1] / "conf"


@pytest.mark.parametrize("name", ["paper45", "paper5", "edges20", "features9", "folder"])
def test_db_group_files_build_valid_params(name):
    cfg = OmegaConf.load(CONF / "db" / f"{name}.yaml")
    params = tj.DatabaseParams.from_dict(OmegaConf.to_container(cfg.params))
    assert params.normal_radius == 0.007 and params.feature_radius == 0.010
    if cfg.objects is not None:
        assert len(tj.object_names(cfg.objects)) > 0
    assert params == tj.DatabaseParams()      # the files carry the library defaults


def test_bad_params_name_the_field():
    with pytest.raises(ValueError, match=r"db\.voxel: unknown field of DatabaseParams"):
        tj.DatabaseParams.from_dict({"voxel": 0.01})
    with pytest.raises(ValueError, match=r"db\.fine_res: must be positive"):
        tj.DatabaseParams.from_dict({"fine_res": -1.0})
    with pytest.raises(ValueError, match=r"db\.field_resolution: expected an integer"):
        tj.DatabaseParams.from_dict({"field_resolution": 64.5})
    with pytest.raises(ValueError, match=r"db\.scanner\.rays: unknown field of ScannerConfig"):
        tj.DatabaseParams.from_dict({"scanner": {"rays": 3}})
    p = tj.DatabaseParams.from_dict({"coarse_res": 0.005, "scanner": {"n_side": 64}})
    assert p.coarse_res == 0.005 and p.scanner.n_side == 64


def test_a_partial_nested_block_keeps_the_enclosing_default():
    """A nested mapping that sets some fields takes the others from the enclosing default: a
    variant's ``ransac: {refine_top: 0}`` for BRICPPF keeps BRICPPF's per-object quota and
    geometric registrations (the nested class's own defaults are the paper's, and taking them
    silently turned both off), two levels down as well (recognition by parts)."""
    from tactile_jax.estimation.part_recognition import PartRecognitionParams
    from tactile_jax.experiment.config import estimator_run_config
    from_dict = tj.from_dict

    own = tj.BRICPPFParams().ransac
    p = from_dict(tj.BRICPPFParams, {"ransac": {"w_prune": 1000}}, "estimator")
    assert p.ransac.w_prune == 1000 and p.ransac.prune_per_object and p.ransac.geometric_registrations == -1
    assert p.ransac == dataclasses.replace(own, w_prune=1000)
    deep = from_dict(PartRecognitionParams, {"bricppf": {"psi": 0.5, "ransac": {"w_prune": 500}}}, "estimator")
    want = PartRecognitionParams().bricppf
    assert deep.bricppf.psi == 0.5 and deep.bricppf.n_particles == want.n_particles
    assert deep.bricppf.ransac.prune_per_object and deep.bricppf.ransac.geometric_registrations == 0
    assert deep.bricppf.ransac.w_prune == 500
    with pytest.raises(ValueError, match=r"estimator\.bricppf\.ransac\.w: unknown field of RansacParams"):
        from_dict(PartRecognitionParams, {"bricppf": {"ransac": {"w": 5}}}, "estimator")
    with pytest.raises(ValueError, match=r"estimator\.ransac\.geometric_registrations: must be between"):
        from_dict(tj.BRICPPFParams, {"ransac": {"geometric_registrations": 201}}, "estimator")
    # an experiment variant: BRICPPF with one Batch RANSAC field set, and Batch RANSAC alone,
    # which stays the paper's (exact top-W, triplet registration) with its case's N and R
    b = estimator_run_config({"name": "bricppf", "ransac": {"refine_top": 0}}, 5, "random", 1).bricppf.ransac
    assert b.refine_top == 0 and b.prune_per_object and b.geometric_registrations == -1
    r = estimator_run_config({"name": "batch_ransac", "case": "b", "ransac": {"triplet_batch": 10}},
                             5, "random", 1).bricppf.ransac
    assert (r.n_triplets, r.n_registrations, r.triplet_batch) == (50, 200, 10)
    assert not r.prune_per_object and r.geometric_registrations == 0 and r.refine_top == tj.RansacParams().refine_top


def test_grasp_options_turn_the_clouds_grasp_ids_on():
    """``ransac.triplets_within_grasp`` and ``wrist_correction`` read each contact's grasp, so a run with either keeps them
    (``fusion.grasp_ids``); without it the cloud stays as before (no grasp ids, the same programs)."""
    from tactile_jax.experiment.config import estimator_run_config

    on = estimator_run_config({"name": "bricppf", "ransac": {"triplets_within_grasp": True}}, 5, "random", 1)
    assert on.bricppf.ransac.triplets_within_grasp and on.fusion.grasp_ids
    off = estimator_run_config({"name": "bricppf"}, 5, "random", 1)
    assert not off.bricppf.ransac.triplets_within_grasp and not off.fusion.grasp_ids
    assert tj.static_part(on) != tj.static_part(off)
    wrist = estimator_run_config({"name": "bricppf", "wrist_correction": True}, 5, "random", 1)
    assert wrist.bricppf.wrist_correction and wrist.fusion.grasp_ids
