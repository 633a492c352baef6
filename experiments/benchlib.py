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
