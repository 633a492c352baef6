"""Hydra multirun support: every job of a ``-m`` sweep validated before the first starts
(:class:`SweepCheck`), and the combined table written at the end (:class:`SweepTable`).
"""

from __future__ import annotations

import sys
from pathlib import Path


from ..config import ConfigError
from .config import experiment_from_config
from .summary import combine_summaries


def sweep_errors(config) -> list[str]:
    """Validate every job of a hydra multirun before the first one starts: expand the sweep's
    overrides (``a=1,2 b=x,y``: the four combinations, as hydra's basic sweeper does), compose
    each job's config and check it with :func:`experiment_from_config`. Returns one line per
    invalid job, naming its overrides and the field; empty when every job is valid."""
    import itertools

    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    task = list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    parsed = OverridesParser.create().parse_overrides(task)
    choices = [[f"{o.get_key_element()}={v}" for v in o.sweep_string_iterator()] if o.is_sweep_override()
               else [o.input_line] for o in parsed]
    loader = GlobalHydra.instance().config_loader()
    errors = []
    for job in itertools.product(*choices):
        cfg = loader.load_sweep_config(config, list(job))
        plain = OmegaConf.to_container(cfg, resolve=False)
        plain.pop("hydra", None)
        plain = OmegaConf.to_container(OmegaConf.create(plain), resolve=True)
        if plain.get("experiment", {}).get("kind") == "descriptors":     # Fig. A1: no runs to check
            continue
        try:
            experiment_from_config(plain)
        except ConfigError as e:
            errors.append(f"{' '.join(job) or '(defaults)'}: {e}")
    return errors


try:  # hydra callbacks: check every job of a multirun before the first; the combined table at the end
    from hydra.experimental.callback import Callback as _Callback

    class SweepCheck(_Callback):
        """``hydra.callbacks.sweep_check._target_: tactile_jax.experiment.SweepCheck``: before a
        ``-m`` sweep runs its first job, every job's config is validated; one invalid job stops
        the sweep before any work (exit status 2), with one line per invalid job."""

        def on_multirun_start(self, config, **kwargs) -> None:
            errors = sweep_errors(config)
            if errors:
                print(f"config error: {len(errors)} job(s) of this sweep cannot run, so none was started:\n"
                      + "\n".join(f"  {e}" for e in errors), file=sys.stderr)
                raise SystemExit(2)

    class SweepTable(_Callback):
        """``hydra.callbacks.sweep_table._target_: tactile_jax.experiment.SweepTable``: after
        ``-m`` sweeps, writes ``sweep.md`` / ``sweep.csv`` in the sweep directory."""

        def on_multirun_end(self, config, **kwargs) -> None:
            d = Path(config.hydra.sweep.dir)
            if d.exists():
                print(combine_summaries(d))
except Exception:  # pragma: no cover - hydra may not import (a mismatched antlr4 runtime); the rest works without it
    pass
