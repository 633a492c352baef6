"""Run an experiment (a paper figure, the demo or a sweep) from the hydra configs in ``conf/``.

    python -m experiments.run                                  # the demo experiment
    python -m experiments.run experiment=fig14                 # one paper figure (paper scale)
    python -m experiments.run experiment=fig17 scale=small     # minutes on a CPU
    python -m experiments.run -m estimator.psi=0.5,0.8,0.95 estimator.n_particles=25,100,400

Writes into hydra's output directory (``outputs/<experiment>/<overrides>``): ``records/`` (one
CSV and NPZ per finished chunk of runs), ``runs.csv``, ``summary.json``, ``summary.md`` and
``figure.png`` / ``figure.pdf``. The same command again resumes a killed run. A multirun also
writes ``multirun/<experiment>/sweep.md``, one table over its jobs.
"""

from __future__ import annotations

import hashlib
import logging
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

import tactile_jax as tj


def _dirname(overrides: str) -> str:
    """A job's output folder name from its overrides: readable, and hashed when too long for a
    file name (the same overrides always give the same folder, so a rerun resumes)."""
    s = overrides.replace("/", "_") or "default"
    return s if len(s) <= 120 else f"{s[:80]}-{hashlib.sha1(s.encode()).hexdigest()[:10]}"


OmegaConf.register_new_resolver("tj_dirname", _dirname, replace=True)
log = logging.getLogger("tactile_jax.run")


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    out = HydraConfig.get().runtime.output_dir
    plain = OmegaConf.to_container(cfg, resolve=True)
    if plain.get("experiment", {}).get("kind") == "descriptors":       # Fig. A1: no runs
        e = plain["experiment"]
        db = tj.load_database(plain["db"]["objects"])
        tj.analysis.run_descriptiveness(db, out, e["normal_radius"], e["feature_radius"], tuple(e.get("paper", ())))
        print(open(f"{out}/summary.md").read())
        print(f"summary and figure in {out}")
        return
    try:
        # a frozen, validated config: nothing mutable reaches jit
        exp = tj.experiment_from_config(plain)
    except tj.ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        raise SystemExit(2)
    before = tj.run_program_stats()
    try:
        tj.run_experiment(exp, out)
    except (tj.ConfigError, tj.MeshLoadError, tj.RecordError, tj.FolderBusy) as e:
        # checked before any work (a database object, a mesh, a record, a busy folder): the
        # message names what to fix, so no traceback
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    after = tj.run_program_stats()
    # one line per job in <job>/run.log: a sweep over real values, seeds or profiles at fixed
    # shapes compiles its run program in the first job only (the jobs share this process)
    log.info("run programs: %d new in this job, %d in this process (compiled programs persist in %s)",
             after["programs"] - before["programs"], after["programs"], tj.compilation_cache_dir())
    print(open(f"{out}/summary.md").read())
    print(f"results, summary and figure in {out}")


if __name__ == "__main__":
    main()
