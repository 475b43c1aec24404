"""Occlusion of every output of both CNN heads: Captum per target, Captum batched, and the incremental engine.

Seconds per image to explain all 8 outputs (4 regression + 4 classification, plus the regression
mean) of the Table I multi-task CNN (fp32) at the given stride (default 1, the finest) on 64x64
frames of the training world, sky rows excluded, all measured in the same run:

- per-target: :meth:`CNNOcclusion.attribute` per head, one ``captum.attr.Occlusion`` call per output,
  one patched image per forward pass (``perturbations_per_eval=1``, Captum's default);
- batched: :meth:`CNNOcclusion.attribute_all` with ``engine="captum"`` (the previous fast path), one
  Captum call whose forward returns all 8 outputs, ``--batch`` images per forward pass;
- incremental: :meth:`CNNOcclusion.attribute_all` (default engine), only the change a patch makes
  propagated, through the feature-map windows it can reach; patches over sky rows only skipped;
  best of ``--repeats`` (and once with no rows excluded, so nothing skipped, for reference);

the ratios of their times to the incremental's (issue 17's target: at most 1.5 s at stride 1), the
largest difference between the incremental maps and each Captum path's (they must agree to 1e-6),
and each path's largest difference from the exact maps (the incremental engine on a float64 copy of
the network). The fresh network's weights are scaled by ``--scale`` (default 3) so that its outputs
reach a few units, like distances in metres, and the maps are far from flat. SmoothGrad of all
outputs is timed too, for reference. All paths run in the same process with the same allocator
setting (glibc mallopt as the CLI uses, unless --no-mallopt).

    python benchmarks/bench_explain.py [--images 1] [--stride 1] [--threads 1] [--batch 256] [--repeats 3]
        [--scale 3] [--no-per-target] [--no-smoothgrad]
"""

from __future__ import annotations

import argparse
import copy
import time
from collections.abc import Callable

import numpy as np
import torch

from sim2d.batch import BatchSim, start_poses
from sim2d.world import load_world
from xfuzzy.explain.saliency import (
    CNNOcclusion,
    CNNSmoothGrad,
    SaliencyMaps,
    batched_perturbations,
    occlusion_patches,
    sky_rows_from_camera,
)
from xfuzzy.vision.inference import configure_allocator
from xfuzzy.vision.models import CNNConfig, DistanceCNN

Maps = dict[str, SaliencyMaps]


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
    ap.add_argument(
        "--scale",
        type=float,
        default=3.0,
        help="multiply the fresh network's weights (default 3: outputs up to ~3, like distances in metres;"
        " at 1 they stay below 0.1 and the regression maps below 1e-5 m^2)",
    )
    ap.add_argument("--repeats", type=int, default=3, help="runs of the incremental engine (best kept)")
    ap.add_argument("--no-per-target", action="store_true", help="skip the slow one-Captum-call-per-output path")
    ap.add_argument("--no-smoothgrad", action="store_true", help="skip the SmoothGrad reference")
    ap.add_argument("--no-mallopt", action="store_true", help="keep glibc's default allocator thresholds")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    allocator = "default" if args.no_mallopt else ("mallopt" if configure_allocator() else "default (no glibc)")
    images, sky = frames(args.images)
    net = DistanceCNN(CNNConfig())
    with torch.no_grad():  # larger weights: maps well above the 1e-6 agreement asked for
        for p in net.parameters():
            p.mul_(args.scale)
    occ = CNNOcclusion(net, sky_rows=sky)
    n = len(images)
    patches = occlusion_patches(64, 64, 4, args.stride)
    ppe = batched_perturbations(n, patches, args.batch)
    print(
        f"{n} image(s) 64x64, stride {args.stride}, window 4: {patches} patches x 8 outputs; torch "
        f"{torch.__version__}, {torch.get_num_threads()} thread(s), allocator {allocator}"
    )

    def timed(fn: Callable[[], Maps]) -> tuple[float, Maps]:  # (seconds per image, result)
        t0 = time.perf_counter()
        out = fn()
        return (time.perf_counter() - t0) / n, out

    def max_diff(a: Maps, b: Maps) -> tuple[str, bool]:  # "regression / classification", NaN rows the same
        diff = " / ".join(f"{float(np.nanmax(np.abs(a[h].maps - b[h].maps))):.1e}" for h in b)
        same_nan = all(np.array_equal(np.isnan(a[h].maps), np.isnan(b[h].maps)) for h in b)
        return diff, same_nan

    runs = [timed(lambda: occ.attribute_all(images, stride=args.stride)) for _ in range(max(1, args.repeats))]
    t_inc, inc = min(runs, key=lambda r: r[0])
    t_batch, batch = timed(
        lambda: occ.attribute_all(images, stride=args.stride, perturbations_per_eval=ppe, engine="captum")
    )
    t_all, every_row = timed(lambda: CNNOcclusion(net).attribute_all(images, stride=args.stride))
    rows: list[tuple[str, float, Maps]] = [
        (f"incremental engine, best of {len(runs)}", t_inc, inc),
        (f"Captum batched, one call, {ppe} patches per pass", t_batch, batch),
    ]
    if not args.no_per_target:
        t_base, base = timed(
            lambda: {h: occ.attribute(images, head=h, stride=args.stride) for h in ("regression", "classification")}
        )
        rows.append(("Captum per target, 1 patch per pass", t_base, base))
    # Exact maps: the incremental engine on a float64 copy (the tests check it against a float64 hand loop).
    exact = CNNOcclusion(copy.deepcopy(net).double(), sky_rows=sky).attribute_all(images, stride=args.stride)
    print("max |map differences|: regression / classification head")
    for name, t, maps in rows:
        line = f"{name:<47}: {t:7.3f} s/image"
        if maps is not inc:
            diff, same_nan = max_diff(inc, maps)
            line += f" ={t / t_inc:6.1f}x the incremental's; |incremental - this| {diff} (same NaN rows: {same_nan});"
        print(f"{line} |this - exact| {max_diff(maps, exact)[0]}")
    print(
        f"{'incremental, no rows excluded (no sky skip)':<47}: {t_all:7.3f} s/image"
        f" (|this - Captum batched| off the sky {max_diff(every_row, batch)[0]})"
    )
    scale = {h: float(np.nanmax(np.abs(exact[h].maps))) for h in exact}
    print(
        f"largest |map|: regression {scale['regression']:.2e} m^2, classification {scale['classification']:.2e}; "
        f"exact = the incremental engine in float64"
    )
    print(f"target (issue 17, stride 1): incremental <= 1.5 s/image: {'met' if t_inc <= 1.5 else 'NOT met'}")
    print(f"incremental runs: {', '.join(f'{t:.3f}' for t, _ in runs)} s/image")

    if not args.no_smoothgrad:
        sg = CNNSmoothGrad(net, sky_rows=sky)
        t0 = time.perf_counter()
        for h in ("regression", "classification"):
            sg.attribute(images, head=h)
        print(f"{'SmoothGrad, 8 outputs x 10 samples (reference)':<48}: {(time.perf_counter() - t0) / n:7.3f} s/image")


if __name__ == "__main__":
    main()
