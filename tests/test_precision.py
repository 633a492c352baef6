"""Full float32 matmuls by default (tactile_jax/__init__.py): the GPU's TensorFloat32 default
would round every pose product and feature ranking to 10-bit mantissas."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp

import tactile_jax as tj


def _precision_after_import(env_value: str) -> str:
    env = dict(os.environ, JAX_DEFAULT_MATMUL_PRECISION=env_value)
    code = "import tactile_jax, jax; print(jax.config.jax_default_matmul_precision)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_import_sets_full_float32_unless_the_user_chose():
    if "JAX_DEFAULT_MATMUL_PRECISION" not in os.environ:
        assert jax.config.jax_default_matmul_precision == "highest"
    # a user's own choice is left as it is (a fresh process: the choice must come before import)
    assert _precision_after_import("tensorfloat32") == "tensorfloat32"


def test_traced_pose_products_ask_for_the_highest_precision():
    T = jnp.eye(4).at[:3, 3].set(jnp.array([0.4, -0.3, 0.5]))
    text = jax.jit(tj.geometry.transform).lower(T, jnp.ones((8, 3))).as_text()
    assert "dot_general" in text and "HIGHEST" in text and "DEFAULT" not in text
