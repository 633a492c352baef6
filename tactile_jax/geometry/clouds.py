"""The masked point cloud at the estimators' boundary: a fixed-capacity (M, 3) buffer with a
validity mask (M,). Checked once, on shapes only (so also under jit, where shapes are known)."""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["masked_cloud"]


def masked_cloud(points, mask, name: str = "points") -> tuple:
    """``(points, mask)`` checked: points (M, 3), mask (M,). A cloud with no slots at all
    (M = 0, e.g. ``np.zeros((0, 3))``) becomes one invalid slot, so it means what an all-False
    mask means ("no point yet") instead of failing inside a gather; every other shape is an
    error naming ``name``."""
    ps, ms = jnp.shape(points), jnp.shape(mask)
    if len(ps) != 2 or ps[1] != 3:
        raise ValueError(f"{name}: a cloud must be (M, 3), got shape {ps}")
    if ms != (ps[0],):
        raise ValueError(f"{name}: the mask must be ({ps[0]},), one flag per point, got shape {ms}")
    if ps[0] == 0:
        return jnp.zeros((1, 3), jnp.result_type(points)), jnp.zeros((1,), bool)
    return points, mask
