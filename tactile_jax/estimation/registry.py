"""The estimator protocol of a run, and the registry that names the estimators.

Every estimator a run can use is a pair of pure functions over a NamedTuple state::

    state = init(key, db, params)                        # before the first exploration step
    state, info = step(key, state, obs, db, params)      # once per exploration step

``obs`` is the step's :class:`~tactile_jax.estimation.bricppf.Observation` (the fused contact
cloud and PC_free), ``params`` the run's :class:`~tactile_jax.estimation.bricppf.BRICPPFParams`
(which nests the :class:`~tactile_jax.estimation.batch_ransac.RansacParams`), and ``info`` a
:class:`~tactile_jax.estimation.bricppf.StepInfo` (the answer: obj, T_world_obj, score; ess and
ICP iterations where the estimator has them). :func:`tactile_jax.simulate_run` looks the run's
``estimator`` name up here and calls only these two functions, inside its ``lax.scan``.

A new estimator is one module with its ``init`` and ``step`` plus one line,
``register_estimator("name", Estimator(init, step))``; ``RunConfig(estimator="name")`` then runs
it (README, "A new estimator"). Built in: ``bricppf`` (Algorithm 1: its particles start dead, so
the first step initialises them from Batch RANSAC) and ``batch_ransac`` (§4.3.2 alone, with no
state: the best of the step's N·R hypotheses).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax.numpy as jnp

from .batch_ransac import batch_ransac, best
from .bricppf import StepInfo, dead_state, step as bricppf_step

__all__ = ["Estimator", "register_estimator", "get_estimator", "estimator_names", "BUILT_IN", "NoState"]


class Estimator(NamedTuple):
    """``init(key, db, params) -> state`` and ``step(key, state, obs, db, params) -> (state, StepInfo)``:
    pure, jit-able, written for one run (``simulate_run`` is vmapped over runs)."""

    init: Callable
    step: Callable


class NoState(NamedTuple):
    """The state of an estimator that keeps none between steps (Batch RANSAC alone)."""


def _bricppf_init(key, db, params):
    return dead_state(params.n_particles)


def _ransac_init(key, db, params):
    return NoState()


def _ransac_step(key, state, obs, db, params):
    o, T, s = best(batch_ransac(key, db, obs.contacts, obs.contact_mask, params.ransac, obs.contact_grasp))
    return state, StepInfo(o, T, s, jnp.zeros(()), jnp.zeros(()))


_REGISTRY: dict[str, Estimator] = {
    "bricppf": Estimator(_bricppf_init, bricppf_step),
    "batch_ransac": Estimator(_ransac_init, _ransac_step),
}
#: the estimators of the package itself; their code is part of the package's hash, so their
#: traced programs may persist across processes (compile_cache.ExportedProgram)
BUILT_IN = tuple(_REGISTRY)


def register_estimator(name: str, estimator: Estimator) -> None:
    """Make ``estimator`` available to runs as ``RunConfig(estimator=name)``. A built-in name
    cannot be replaced (the recorded results name them)."""
    if not isinstance(estimator, Estimator):
        raise TypeError(f"register_estimator: expected an Estimator(init, step), got {type(estimator).__name__}")
    if name in BUILT_IN:
        raise ValueError(f"register_estimator: {name!r} is built in; choose another name")
    _REGISTRY[name] = estimator


def get_estimator(name: str) -> Estimator:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"estimator.name: {name!r} is not one of {estimator_names()} "
                         "(a new one: tactile_jax.estimation.register_estimator)") from None


def estimator_names() -> tuple[str, ...]:
    return tuple(_REGISTRY)
