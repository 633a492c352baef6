"""The ablation notebooks execute end to end (nbclient) with tiny settings: the suite's shared tiny
configuration (tests/test_experiment.py TINY: 8 particles, Ψ 0.8, 3 steps, chunks of 2), one
setting each, so that the notebook's one program is the tiny experiment's, read from the
compilation cache. (A second setting, Ψ = 0.5 or 12 particles, would compile a whole-run program
of its own, 80-100 s each on two cores, for nothing the sweep test and tests/test_params.py do not
check already: that a count retraces and a real value does not.)"""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
TINY = {"ablation_psi.ipynb": "PSI = [0.8]", "ablation_particles.ipynb": "N_PARTICLES = [8]"}


@pytest.mark.parametrize("name", sorted(TINY))
def test_notebook_runs_with_tiny_settings(name, db45, cache_dir, tmp_path, monkeypatch):
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1, "one cell tagged 'parameters'"
    params[0].source = "\n".join([TINY[name], 'OBJECTS = ["sphere"]', "N_RUNS = 2", "N_STEPS = 3",
                                  'PROFILE = "ground"', "TINY = True", f'OUT = "{tmp_path / "out"}"'])
    monkeypatch.setenv("TACTILE_JAX_CACHE", str(cache_dir))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    NotebookClient(nb, timeout=1800, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    out = tmp_path / "out"
    assert (out / "ablation.png").stat().st_size > 0 and (out / "summary.json").exists()
    last = nb.cells[-2].outputs                          # the plotting cell returns the rates
    text = "".join(o.get("data", {}).get("text/plain", "") for o in last)
    assert text.count(":") == 1, text                     # one final rate per setting
