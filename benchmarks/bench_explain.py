"""Occlusion of every output of both CNN heads: the plain one-Captum-call-per-target use against the fast path.

Prints seconds per image to explain all 8 outputs (4 regression + 4 classification, plus the
regression mean) of the Table I multi-task CNN at the given stride (default 1, the finest) on
64x64 frames of the training world:

- baseline: :meth:`CNNOcclusion.attribute` per head, one ``captum.attr.Occlusion`` call per output,
  one patched image per forward pass (``perturbations_per_eval=1``, Captum's default);
- fast: :meth:`CNNOcclusion.attribute_all`, one Captum call whose forward returns all 8 outputs,
  with ``perturbations_per_eval`` patches per forward pass;

their ratio (target: at least 2x), and the largest difference between the two sets of maps (they
must agree to 1e-6). SmoothGrad of all outputs is timed too, for reference. Both paths run in the
same process with the same allocator setting (glibc mallopt as the CLI uses, unless --no-mallopt).

    python benchmarks/bench_explain.py [--images 1] [--stride 1] [--threads 1] [--batch 256]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from sim2d.batch import BatchSim, start_poses
from sim2d.world import load_world
from xfuzzy.explain.saliency import (
    CNNOcclusion,
    CNNSmoothGrad,
    batched_perturbations,
    occlusion_patches,
    sky_rows_from_camera,
)
from xfuzzy.vision.inference import configure_allocator
from xfuzzy.vision.models import CNNConfig, DistanceCNN


def frames(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n camera frames of the training world (robots at its start poses, jittered) and the sky rows."""
    world = load_world("train")
    rng = np.random.default_rng(0)
    poses = start_poses(world, n) + rng.normal(0.0, [0.05, 0.05, 0.2], (n, 3))
    sim = BatchSim(world, poses)
    return sim.render(), sky_rows_from_camera(sim.camera)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=1)
    ap.add_argument("--stride", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1: a shared machine)")
    ap.add_argument("--batch", type=int, default=256, help="images per forward pass on the fast path")
    ap.add_argument("--no-mallopt", action="store_true", help="keep glibc's default allocator thresholds")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    allocator = "default" if args.no_mallopt else ("mallopt" if configure_allocator() else "default (no glibc)")
    images, sky = frames(args.images)
    net = DistanceCNN(CNNConfig())
    occ = CNNOcclusion(net, sky_rows=sky)
    n = len(images)
    patches = occlusion_patches(64, 64, 4, args.stride)
    ppe = batched_perturbations(n, patches, args.batch)
    print(
        f"{n} image(s) 64x64, stride {args.stride}, window 4: {patches} patches x 8 outputs; torch "
        f"{torch.__version__}, {torch.get_num_threads()} thread(s), allocator {allocator}"
    )

    t0 = time.perf_counter()
    base = {h: occ.attribute(images, head=h, stride=args.stride) for h in ("regression", "classification")}
    t_base = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    fast = occ.attribute_all(images, stride=args.stride, perturbations_per_eval=ppe)
    t_fast = (time.perf_counter() - t0) / n
    diff = max(float(np.nanmax(np.abs(fast[h].maps - base[h].maps))) for h in base)
    same_nan = all(np.array_equal(np.isnan(fast[h].maps), np.isnan(base[h].maps)) for h in base)

    sg = CNNSmoothGrad(net, sky_rows=sky)
    t0 = time.perf_counter()
    for h in ("regression", "classification"):
        sg.attribute(images, head=h)
    t_sg = (time.perf_counter() - t0) / n

    print(f"baseline  one Captum call per output, 1 patch per pass : {t_base:8.2f} s/image")
    print(f"fast      one call, 8 outputs, {ppe:4d} patches per pass : {t_fast:8.2f} s/image")
    print(
        f"speed-up  {t_base / t_fast:.1f}x (target >= 2x); max |fast - baseline| = {diff:.2e}, "
        f"excluded rows identical: {same_nan}"
    )
    print(f"SmoothGrad, 8 outputs x 10 samples (reference)         : {t_sg:8.2f} s/image")


if __name__ == "__main__":
    main()
