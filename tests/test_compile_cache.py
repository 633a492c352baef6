"""The exported-program cache (tactile_jax.compile_cache.ExportedProgram) on a small program:
read back traced, it gives bit-identical results to plain jit; every change of what the trace
depends on is a miss; a damaged entry is a miss, never a wrong program."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tactile_jax import compile_cache as cc


class State(NamedTuple):
    p_obj: jax.Array
    w: jax.Array


def kernel(state, key_data, x):
    """A state pytree, key data (an exported program takes no typed key) and an array in; a
    pytree out."""
    key = jax.random.wrap_key_data(key_data)
    noise = jax.random.normal(key, state.p_obj.shape)
    p = state.p_obj * x[:, None] + noise
    return State(p, jax.nn.log_softmax(state.w + p.sum(-1))), {"mean": p.mean()}


def args(n=5):
    s = State(jnp.arange(3 * n, dtype=jnp.float32).reshape(n, 3), jnp.zeros(n))
    return s, jax.random.key_data(jax.random.key(3)), jnp.linspace(0.5, 1.5, n)


@pytest.fixture
def folder(tmp_path):
    return tmp_path / "exported"


def same(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_read_back_equals_jit_and_skips_the_trace(folder):
    want = jax.jit(kernel)(*args())
    first = cc.ExportedProgram("toy", kernel, static=("a", 1), folder=folder)
    same(first(*args()), want)
    assert (first.traced, first.loaded) == (1, 0)
    assert len(list(folder.glob("toy-*.bin"))) == 1
    second = cc.ExportedProgram("toy", kernel, static=("a", 1), folder=folder)   # as a new process would
    same(second(*args()), want)
    same(second(*args()), want)                                    # held in memory after that
    assert (second.traced, second.loaded) == (0, 1)


def test_another_static_part_or_shape_is_a_new_entry(folder):
    cc.ExportedProgram("toy", kernel, static=("a", 1), folder=folder)(*args())
    other = cc.ExportedProgram("toy", kernel, static=("a", 2), folder=folder)
    other(*args())
    assert (other.traced, other.loaded) == (1, 0)
    same(other(*args(7)), jax.jit(kernel)(*args(7)))
    assert other.traced == 2 and len(list(folder.glob("toy-*.bin"))) == 3


def test_a_damaged_entry_is_traced_again(folder):
    want = jax.jit(kernel)(*args())
    cc.ExportedProgram("toy", kernel, static=0, folder=folder)(*args())
    (entry,) = folder.glob("toy-*.bin")
    blob = bytearray(entry.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    entry.write_bytes(bytes(blob))
    again = cc.ExportedProgram("toy", kernel, static=0, folder=folder)
    same(again(*args()), want)
    assert (again.traced, again.loaded) == (1, 0)
    entry.write_bytes(b"short")
    same(cc.ExportedProgram("toy", kernel, static=0, folder=folder)(*args()), want)


def test_off_disk_it_is_plain_jit(tmp_path):
    p = cc.ExportedProgram("toy", kernel, static=0, folder=tmp_path, on_disk=False)
    same(p(*args()), jax.jit(kernel)(*args()))
    assert (p.traced, p.loaded) == (1, 0) and not any(tmp_path.iterdir())
