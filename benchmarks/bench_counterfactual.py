"""Cost of the counterfactuals of one decision (``xfuzzy why``, the report's timeline).

For a lidar bundle (random 10-rule TSK) and a hybrid one (the Table I CNN on the default 64 x 64
camera, fresh weights scaled by ``--scale`` so that the eq. 9 distances vary, and the same rules),
``--poses`` decisions along a circle round the training world's block: each gets both searches of
:func:`xfuzzy.explain.counterfactual.counterfactuals` (the pose: sideways shifts and turns, decided
:data:`~xfuzzy.explain.counterfactual.BATCH` candidates at a time; the nearest wall: one moved world
per candidate). The baseline, in the same run on the same decisions, is the same search deciding one
candidate at a time (``BATCH = 1``: the same answers, which the script checks): the ratio says what
batching the renders and the CNN buys. The issue's budget is 2 s per decision on this machine.

    python benchmarks/bench_counterfactual.py [--poses 12] [--scale 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import xfuzzy.explain.counterfactual as cf
from sim2d import CameraConfig, load_world
from xfuzzy.bundle import save_bundle
from xfuzzy.control.hybrid import HybridController
from xfuzzy.explain.load import load_controller
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN

#: The issue's budget per decision, s.
BUDGET_S = 2.0


def bundles(root: Path, scale: float) -> dict[str, Path]:
    """A lidar bundle (random rules) and a hybrid one (the Table I CNN, weights scaled, + the same rules)."""
    tsk = TSK.uniform(np.random.default_rng(0), input_range=(0.0, 3.0))
    net = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(scale)
        net.regression.bias.add_(1.0)
    net.camera = CameraConfig()
    save_bundle(tsk, root / "tsk")
    save_bundle(HybridController(cnn=net, fnn=tsk, camera=CameraConfig()), root / "hybrid")
    return {"lidar": root / "tsk", "hybrid": root / "hybrid"}


def circle(n: int) -> np.ndarray:
    """n poses (n, 3) on a circle round the block of the training world, heading along it."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    xy = np.array([4.0, 4.0]) + np.array([2.6, 2.2]) * np.stack([np.cos(a), np.sin(a)], axis=1)
    return np.column_stack([xy, a + np.pi / 2])


def timed(loaded: object, poses: np.ndarray, batch: int) -> tuple[list[float], list[dict]]:
    """Seconds per decision and the answers, with ``batch`` candidates decided at a time."""
    cf.BATCH = batch
    world = load_world("train")
    times, answers = [], []
    for pose in poses:
        t0 = time.perf_counter()
        answers.append(cf.counterfactuals(loaded, world, pose))  # type: ignore[arg-type]
        times.append(time.perf_counter() - t0)
    return times, answers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--poses", type=int, default=12, help="decisions timed per bundle (default 12)")
    ap.add_argument("--scale", type=float, default=3.0, help="factor on the fresh CNN's weights (default 3)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default 2, as xfuzzy why)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    poses = circle(args.poses)
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; torch threads {args.threads}")
    batch = cf.BATCH
    with tempfile.TemporaryDirectory() as tmp:
        for name, folder in bundles(Path(tmp), args.scale).items():
            loaded = load_controller(folder)
            timed(loaded, poses[:1], batch)  # warm: numba, torch first passes
            fast, found = timed(loaded, poses, batch)
            slow, again = timed(loaded, poses, 1)
            same = all(
                (a[w][k] is None) == (b[w][k] is None) and (a[w][k] is None or a[w][k]["delta"] == b[w][k]["delta"])
                for a, b in zip(found, again, strict=True)
                for w in ("pose", "wall")
                for k in ("flip", "rule")
            )
            hits = sum(v is not None for a in found for w in a.values() for v in w.values())
            f, s = np.asarray(fast), np.asarray(slow)
            print(
                f"{name} ({loaded.label}), {len(poses)} decisions, {hits} of {4 * len(poses)} counterfactuals found: "
                f"median {np.median(f):.3f} s, max {f.max():.3f} s per decision (within {BUDGET_S:g} s: "
                f"{np.mean(f <= BUDGET_S):.0%}); one candidate at a time {np.median(s):.3f} s: "
                f"{np.median(s) / np.median(f):.1f}x; same answers: {same}"
            )
    cf.BATCH = batch
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
