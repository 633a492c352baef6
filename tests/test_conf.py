"""The hydra config files are valid against the library's parameter objects."""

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
