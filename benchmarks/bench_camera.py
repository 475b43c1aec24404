"""Camera rendering against one forward pass of the Table I CNN, per frame, in one run.

Prints frames per second of ``sim2d.Camera.render`` for N robots at 64x64, the CNN's images per
second at the same batch (plain eager fp32, ``torch.inference_mode``), and the render cost as a
fraction of the CNN's (target: at most 25%, so that training with the CNN in the loop is bound by
the CNN and not by the world).

    python benchmarks/bench_camera.py [--robots 32] [--repeats 50]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from sim2d.batch import start_poses
from sim2d.camera import Camera
from sim2d.config import CameraConfig
from sim2d.world import load_world
from xfuzzy.vision.models import CNNConfig, DistanceCNN, flops_per_image


def per_call(fn, repeats: int) -> float:
    fn()
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - t0) / repeats)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--supersample", type=int, default=1)
    args = ap.parse_args()
    world = load_world("train")
    rng = np.random.default_rng(0)
    poses = start_poses(world, args.robots) + rng.normal(0, 0.1, (args.robots, 3))
    cam = Camera(world, CameraConfig(supersample=args.supersample))
    t_render = per_call(lambda: cam.render(poses), args.repeats)
    net = DistanceCNN(CNNConfig()).eval()
    x = torch.from_numpy(cam.render(poses)).permute(0, 3, 1, 2).float().div(255)

    def forward() -> None:
        with torch.inference_mode():
            net(x)

    t_cnn = per_call(forward, args.repeats)
    from xfuzzy.vision.inference import DistanceEstimator, configure_allocator

    configure_allocator()
    est = DistanceEstimator(net)
    frames = cam.render(poses)
    t_fast = per_call(lambda: est(frames), args.repeats)
    n = args.robots
    gflops = flops_per_image(net.cfg) * n / t_cnn / 1e9
    print(f"batch of N = {n} robots, 64x64 RGB, torch {torch.__version__}, {torch.get_num_threads()} threads")
    us_render, us_cnn = t_render / n * 1e6, t_cnn / n * 1e6
    # fmt: off
    ss = args.supersample
    print(f"  render (supersample {ss}) : {n / t_render:9.0f} frames/s  ({us_render:6.1f} us/frame)")
    if cam.backend == "numba":  # the compiled path against the numpy reference, same frames, same run
        ref = Camera(world, CameraConfig(supersample=ss), backend="numpy")
        t_ref = per_call(lambda: ref.render(poses), max(args.repeats // 10, 3))
        print(f"  numpy reference render  : {t_ref / n * 1e6:9.1f} us/frame  (compiled {t_ref / t_render:.1f}x)")
    print(f"  CNN forward fp32 eager  : {n / t_cnn:9.0f} images/s  ({us_cnn:6.1f} us/image, {gflops:.0f} GFLOP/s)")
    # fmt: on
    print(f"  CNN forward, project path ({est.path}): {n / t_fast:9.0f} images/s  ({t_fast / n * 1e6:6.1f} us/image)")
    print(f"  render / CNN fp32 eager : {t_render / t_cnn:9.1%}  (target <= 25%)")
    print(f"  render / CNN project    : {t_render / t_fast:9.1%}  (target <= 25%)")


if __name__ == "__main__":
    main()
