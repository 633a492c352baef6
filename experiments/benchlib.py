"""Shared bits of the benchmark scripts: the machine label and the Markdown table they print."""

from __future__ import annotations

import dataclasses
import os
import platform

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
