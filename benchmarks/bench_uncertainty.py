"""Cost of the perturbation ensemble (:mod:`xfuzzy.explain.uncertainty`) against one CNN reading.

The Table I CNN (64 x 64 camera, fresh weights) reads ``--frames`` frames of the training world, one
at a time (a control step's batch of one robot) and in batches of ``--batch`` (the report's
measurement), first plainly (the baseline: what the hybrid's loop pays) and then through the ensemble
(every frame under the 6 perturbations, the rules' band and flag), in the same run. The ratio is what
carrying the CNN's uncertainty through the rules costs; 6 members cost about 6 CNN passes.

    python benchmarks/bench_uncertainty.py [--frames 240] [--batch 60] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from sim2d import Camera, CameraConfig, load_world
from xfuzzy.explain.uncertainty import MEMBERS, members_readings, steering_band
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.inference import estimator_for
from xfuzzy.vision.models import CNNConfig, DistanceCNN


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--batch", type=int, default=60)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    net = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(0))
    net.camera = CameraConfig()
    estimator = estimator_for(net)
    tsk = TSK.uniform(np.random.default_rng(0), input_range=(0.0, 3.0))
    a = np.linspace(0, 2 * np.pi, args.frames, endpoint=False)
    poses = np.column_stack([4 + 2.6 * np.cos(a), 4 + 2.2 * np.sin(a), a + np.pi / 2])
    frames = Camera(load_world("train"), net.camera).render(poses)
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; torch threads {args.threads}")
    for size in (1, args.batch):
        chunks = [frames[i : i + size] for i in range(0, len(frames), size)]
        estimator(chunks[0])
        t0 = time.perf_counter()
        for c in chunks:
            tsk.output(np.asarray(estimator(c)))
        one = time.perf_counter() - t0
        t0 = time.perf_counter()
        for c in chunks:
            steering_band(tsk, members_readings(estimator, c))
        ens = time.perf_counter() - t0
        print(
            f"batch {size:3d}: one CNN reading {1000 * one / len(frames):.2f} ms per frame, the {MEMBERS}-member "
            f"ensemble with its band {1000 * ens / len(frames):.2f} ms: {ens / one:.1f}x"
        )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
