"""Shared bits of the benchmark and study scripts: the machine label, the Markdown table they print,
the composed hydra config of ``conf/``, and where a report goes."""

from __future__ import annotations

import dataclasses
import os
import platform
from pathlib import Path

import jax


def machine_label() -> str:
    """``platform:device (N CPU cores, host)`` of the first JAX device."""
    dev = jax.devices()[0]
    return f"{dev.platform}:{getattr(dev, 'device_kind', '')} ({os.cpu_count()} CPU cores, {platform.node()})"


def emit_table(title: str, columns: list[str], rows: list[list[str]], out: str | None = None,
               align: str | None = None) -> str:
    """Print a Markdown table headed ``### title — machine, jax version``; append it to ``out``.

    align: one character per column, ``l`` or ``r`` (default: first left, others right).
    """
    align = align or "l" + "r" * (len(columns) - 1)
    sep = ["---" if a == "l" else "---:" for a in align]
    lines = [f"### {title} — {machine_label()}, jax {jax.__version__}", "",
             "| " + " | ".join(columns) + " |", "|" + "|".join(sep) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    text = "\n".join(lines)
    print(text)
    if out:
        with open(out, "a") as f:
            f.write(text + "\n\n")
    return text


def with_triplet_batch(cfg, triplet_batch: int):
    """``cfg`` (a ``tj.RunConfig``) with Batch RANSAC's triplets scored ``triplet_batch`` at a time
    (0: unchanged), which bounds the candidate entries of one fused kernel."""
    if not triplet_batch:
        return cfg
    p = cfg.bricppf
    return dataclasses.replace(cfg, bricppf=dataclasses.replace(
        p, ransac=dataclasses.replace(p.ransac, triplet_batch=triplet_batch)))


def with_params(p, assignments: list[str]):
    """``p`` (BRICPPFParams) with each ``KEY=VALUE`` set (``ransac.KEY`` inside Batch RANSAC's);
    values are read as YAML scalars (true, 10, 0.5). A wrong key fails with the valid ones."""
    import yaml
    for item in assignments:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--param {item!r}: write KEY=VALUE, e.g. ransac.prune_per_object=false")
        target, name = (p.ransac, key[len("ransac."):]) if key.startswith("ransac.") else (p, key)
        fields = {f.name for f in dataclasses.fields(target)}
        if name not in fields:
            raise SystemExit(f"--param {key}: no such field; {type(target).__name__} has {sorted(fields)}")
        new = dataclasses.replace(target, **{name: yaml.safe_load(value)})
        p = dataclasses.replace(p, ransac=new) if target is p.ransac else new
    return p


def compose_config(overrides: list[str]) -> dict:
    """The hydra config of ``conf/`` (as ``python -m experiments.run`` composes it) with
    ``overrides``, as plain containers."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf
    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return OmegaConf.to_container(compose("config", overrides=overrides), resolve=True)


def publish(md: str, results: Path | None) -> None:
    """Print a report, and write it to ``results`` as well when given (the folder is made)."""
    if results:
        results.parent.mkdir(parents=True, exist_ok=True)
        results.write_text(md)
    print(md)


def timed(f, *args, repeats: int) -> float:
    """Median seconds of ``f(*args)`` over ``repeats`` calls after one untimed (compiling) call."""
    import time

    import numpy as np
    jax.block_until_ready(f(*args))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def pad_grasp_and_fuse(key, fused, g, geom, obj, T_world_obj, fusion):
    """One exploration step's sensing on the ground profile: a random pad-first grasp (up to 3
    tries until a pad reports contact), the sensor model, and its fusion into ``fused``."""
    import tactile_jax as tj
    m, _ = tj.steer_until_contact(key, lambda kp: tj.random_pad_grasp(kp, g, geom, obj, T_world_obj, tj.GROUND.lead_pad),
                                  lambda km, pl: tj.measure(km, g, geom, tj.GROUND, obj, T_world_obj, pl, fusion), 3)
    return tj.fuse(fused, m, g, fusion)


def pitcher_observation(db, geom, g, n_grasps=10):
    """The fused clouds of ``n_grasps`` random pad-first grasps of the pitcher at the origin (ground
    profile, fixed keys): the fixed observation of the step benchmarks, as a ``tj.Observation``."""
    import jax.numpy as jnp

    import tactile_jax as tj
    cfg = tj.RunConfig(n_steps=n_grasps, estimator="batch_ransac")
    obj, T = jnp.int32(db.index("pitcher")), jnp.eye(4)
    sense = jax.jit(lambda fused, k: pad_grasp_and_fuse(k, fused, g, geom, obj, T, cfg.fusion))
    fused = tj.init_fused(jnp.zeros(3), cfg.fusion)
    for i in range(n_grasps):
        fused = sense(fused, jax.random.key(100 + i))
    free, fmask = tj.sensing.free_space_cloud(fused.occ, fused.cloud, cfg.s_obj_max, cfg.bricppf.res_free)
    return tj.Observation(fused.cloud.points, fused.cloud.mask, free, fmask)
