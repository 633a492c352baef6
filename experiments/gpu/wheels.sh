#!/usr/bin/env bash
# On this machine (with network), before a device call: the wheels the offline GPU machine lacks,
# at the versions of constraints.txt, into ./wheels, and the same unpacked and compressed into
# .gpu/site.tar.xz (what common.sh installs; carry [".gpu"]). Both folders are git-ignored.
#   bash experiments/gpu/wheels.sh
# The GPU machine has jax, numpy, scipy, matplotlib (with pillow), chex, optax, tqdm and pytest; the
# list below is the rest of pyproject.toml's dependencies. ../shared/gpu/fetch_wheels.sh alone is
# not enough: it fetches neither shapely, networkx, charset-normalizer, flatbuffers nor embreex,
# and its unpinned manifold3d (4.x) is outside pyproject's range, so tactile_jax would not import
# there (common.sh stops at once with "carry every wheel", after a machine start of minutes).
set -euo pipefail
cd "$(dirname "$0")/../.."
rm -rf wheels && mkdir -p wheels
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
  -c constraints.txt -d wheels \
  mujoco mujoco-core mujoco-studio mujoco-mjx trimesh hydra-core omegaconf rtree manifold3d \
  shapely networkx charset-normalizer flatbuffers embreex 2>&1 | grep -v "^WARNING: Location" || true
# antlr4 4.9.3 (hydra's parser) has no wheel on the index: build one (pure Python)
python3 -m pip wheel -q --no-deps -w wheels antlr4-python3-runtime==4.9.3 2>&1 | grep -v "^WARNING: Location" || true
tmp=$(mktemp -d)
for w in wheels/*.whl; do python3 -m zipfile -e "$w" "$tmp/site"; done
# MuJoCo's viewer app and docs, MJX's test meshes and every package's tests are never imported
# here (import mujoco does not load them): left out, 11 MB less compressed, so that the carried
# tree (the repository, this archive and 500 pybullet meshes for issue25_scale.sh) stays under
# the device's 64 MiB
rm -rf "$tmp/site/mujoco/studio" "$tmp/site/mujoco/doc" "$tmp/site/mujoco/mjx/test_data"
find "$tmp/site" -type d -name tests -prune -exec rm -rf {} +
mkdir -p .gpu && tar cf - -C "$tmp" site | xz -9e -T0 > .gpu/site.tar.xz && rm -rf "$tmp"
# the check common.sh makes on the device, here: every top-level package pyproject needs is there
listing=$(tar tJf .gpu/site.tar.xz | cut -d/ -f2 | cut -d. -f1 | sort -u)
for m in mujoco trimesh hydra omegaconf rtree manifold3d shapely networkx charset_normalizer \
         flatbuffers embreex antlr4; do
  grep -qx "$m" <<< "$listing" || { echo "wheels.sh: $m missing from .gpu/site.tar.xz"; exit 1; }
done
ls wheels && du -sh wheels .gpu/site.tar.xz
