"""The distance CNN's speed: plain eager defaults against the project's settings, in one run.

Forward pass (the control loop's cost): images per second at batch 32 from uint8 frames to S1..S4.
- plain: a fresh subprocess with the default environment (no ``MALLOC_*`` variables, no mallopt),
  fp32, NCHW-contiguous input, ``torch.no_grad``;
- project: this process after :func:`xfuzzy.vision.inference.configure_allocator`, through
  :class:`~xfuzzy.vision.inference.DistanceEstimator` (inference mode, channels-last, bf16 autocast
  where the CPU supports it), with the steps in between reported too.
Training: samples per second of Adam steps at batch 64 on eq. 8, plain (subprocess, defaults, NCHW)
against the project's (mallopt + channels-last, the path of ``train_cnn``), and where the CPU has
native bf16 the same step under bf16 autocast (``train_cnn(precision="auto")`` there).

With ``--bundle`` and ``--dataset`` it also measures the bf16 path's eq. 9 output against fp32 on the
data set's test split: the share of sector readings with the same in/out decision (target >= 99.9%)
and the distance difference where both say "in range" (target <= 0.05 m).

    python benchmarks/bench_cnn.py [--threads 1] [--batch 32] [--seconds 2]
    python benchmarks/bench_cnn.py --bundle runs/x/cnn --dataset runs/x/dataset
    python benchmarks/bench_cnn.py --epochs-on runs/x/dataset --threads 2   # train_cnn's loop, fp32 vs bf16
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from xfuzzy.vision import eq8_loss
from xfuzzy.vision.inference import DistanceEstimator, configure_allocator, cpu_supports_bf16
from xfuzzy.vision.models import CNNConfig, DistanceCNN, flops_per_image
from xfuzzy.vision.train import batch_images


def rate(fn: Callable[[], None], items: int, seconds: float) -> float:
    """Items per second of ``fn`` (best of 3 rounds of about ``seconds / 3`` each, after a warm-up)."""
    for _ in range(3):
        fn()
    t0 = time.perf_counter()
    fn()
    per = max(time.perf_counter() - t0, 1e-6)
    reps = max(int(seconds / 3 / per), 1)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    return items / best


def frames(n: int, size: int = 64, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


def forward_plain(batch: int, seconds: float) -> float:
    net = DistanceCNN(CNNConfig()).eval()
    x = frames(batch)

    def run() -> None:
        with torch.no_grad():
            net(torch.from_numpy(x).permute(0, 3, 1, 2).float().div(255).contiguous())

    return rate(run, batch, seconds)


def training_step(channels_last: bool, batch: int, bf16: bool = False) -> Callable[[], None]:
    net = DistanceCNN(CNNConfig()).channels_last(channels_last)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    x = frames(batch, seed=1)
    rng = np.random.default_rng(2)
    dist = torch.from_numpy(rng.uniform(0.5, 3.0, (batch, 4)).astype(np.float32))
    inr = torch.from_numpy(rng.random((batch, 4)) < 0.7)

    def step() -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):  # as train_cnn's precision "bf16"
            reg, logits = net(batch_images(x, channels_last))
        loss = eq8_loss(reg.float(), logits.float(), dist, inr, alpha=1.0, masked=True).total
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step


def plain_in_subprocess(args: argparse.Namespace) -> dict[str, float]:
    """Run the plain measurements in a fresh interpreter with glibc's default allocator settings."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    cmd = [sys.executable, __file__, "--plain-only", "--threads", str(args.threads), "--batch", str(args.batch)]
    cmd += ["--train-batch", str(args.train_batch), "--seconds", str(args.seconds)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def agreement(bundle: str, dataset: str) -> None:
    """bf16 against fp32 on the test split: same in/out decision, and distance difference where in range."""
    from xfuzzy.vision.dataset import load_dataset

    data = load_dataset(dataset)
    idx = data.indices("test")
    fp32 = DistanceEstimator(bundle, precision="fp32")
    bf16 = DistanceEstimator(bundle, precision="bf16")
    a = np.concatenate([fp32(data.images[idx[s : s + 256]]) for s in range(0, len(idx), 256)])
    b = np.concatenate([bf16(data.images[idx[s : s + 256]]) for s in range(0, len(idx), 256)])
    sentinel = fp32.cfg.sentinel
    same = (a < sentinel) == (b < sentinel)
    both = (a < sentinel) & (b < sentinel)
    diff = np.abs(a - b)[both]
    ok = same.mean() >= 0.999 and (diff.max() if diff.size else 0.0) <= 0.05
    print(f"bf16 vs fp32 on the test split of {dataset} ({len(idx)} frames, {a.size} sector readings):")
    print(f"  same in-range decision : {same.mean():.5f} ({int((~same).sum())} readings differ; target >= 0.999)")
    if diff.size:
        print(
            f"  |distance difference|  : max {diff.max():.4f} m, p99 {np.quantile(diff, 0.99):.4f} m, "
            f"mean {diff.mean():.5f} m (target max <= 0.05 m)"
        )
    print(f"  verdict                : {'bf16 agrees with fp32' if ok else 'bf16 does NOT agree: keep fp32'}")


def epochs_interleaved(dataset: str, rounds: int) -> None:
    """``train_cnn``'s own loop (batches, colour augmentation, Adam, validation) for one epoch on a data set,
    fp32 and bf16 alternately from the same initial weights: training samples per second of each."""
    import tempfile

    from xfuzzy.vision.train import train_cnn

    got: dict[str, list[float]] = {"fp32": [], "bf16": []}
    with tempfile.TemporaryDirectory(prefix="bench-cnn-") as tmp:
        for r in range(rounds):
            for precision in got:
                res = train_cnn(
                    dataset, "multitask", Path(tmp) / f"{precision}{r}", epochs=1, lr=1e-3, color_augment=True,
                    precision=precision, progress=False,
                )  # fmt: skip
                got[precision].append(res.metrics["history"][0]["train_samples_per_second"])
    fp32, bf16 = (max(v) for v in got.values())
    print(f"train_cnn epochs on {dataset}, best of {rounds} interleaved rounds (samples/s):")
    print(f"  fp32 {fp32:8.0f}  (rounds: {', '.join(f'{v:.0f}' for v in got['fp32'])})")
    print(f"  bf16 {bf16:8.0f}  (rounds: {', '.join(f'{v:.0f}' for v in got['bf16'])}) -> {bf16 / fp32:.2f}x fp32")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1: a shared machine)")
    ap.add_argument("--batch", type=int, default=32, help="forward batch (robots per control step)")
    ap.add_argument("--train-batch", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=2.0, help="timing per measurement")
    ap.add_argument("--bundle", help="a cnn bundle: measure bf16 against fp32 on --dataset's test split")
    ap.add_argument("--dataset", help="a data set folder (with --bundle)")
    ap.add_argument("--epochs-on", metavar="DATASET", help="only: train_cnn epochs fp32 vs bf16 on this data set")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds of --epochs-on")
    ap.add_argument("--plain-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    if args.epochs_on:
        if not cpu_supports_bf16():
            raise SystemExit("--epochs-on: this CPU has no native bf16 (train_cnn's 'auto' trains in fp32 here)")
        epochs_interleaved(args.epochs_on, args.rounds)
        return
    if args.plain_only:
        result = {
            "forward": forward_plain(args.batch, args.seconds),
            "train": rate(training_step(False, args.train_batch), args.train_batch, args.seconds),
        }
        print(json.dumps(result))
        return

    plain = plain_in_subprocess(args)
    allocator = configure_allocator()
    net = DistanceCNN(CNNConfig())
    x = frames(args.batch)
    variants = {}
    for name, precision, cl in [
        ("mallopt, fp32, NCHW", "fp32", False),
        ("mallopt, fp32, channels-last", "fp32", True),
    ] + ([("mallopt, bf16 autocast, channels-last", "bf16", True)] if cpu_supports_bf16() else []):
        est = DistanceEstimator(net, precision=precision, channels_last=cl)
        variants[name] = rate(lambda est=est: est(x), args.batch, args.seconds)
    project = DistanceEstimator(net)
    project_rate = rate(lambda: project(x), args.batch, args.seconds)
    train_project = rate(training_step(True, args.train_batch), args.train_batch, args.seconds)
    train_bf16 = (
        rate(training_step(True, args.train_batch, bf16=True), args.train_batch, args.seconds)
        if cpu_supports_bf16()
        else None
    )

    gflop = flops_per_image(CNNConfig()) / 1e9
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), CPU capability "
        f"{torch.backends.cpu.get_cpu_capability()}, native bf16: {cpu_supports_bf16()}, "
        f"mallopt applied: {allocator}"
    )
    print(f"forward, batch {args.batch}, 64x64 uint8 -> S1..S4 ({gflop * 1e3:.1f} MFLOP/image):")
    print(f"  plain eager defaults (subprocess)   : {plain['forward']:8.0f} images/s")
    for name, v in variants.items():
        print(f"  {name:36s}: {v:8.0f} images/s  ({v / plain['forward']:.2f}x)")
    print(
        f"  project settings [{project.path}]: {project_rate:8.0f} images/s  "
        f"({project_rate * gflop:.0f} GFLOP/s) -> ratio {project_rate / plain['forward']:.2f}x (target >= 3x)"
    )
    print(f"training, batch {args.train_batch}, Adam on eq. 8:")
    print(f"  plain eager defaults (subprocess)   : {plain['train']:8.0f} samples/s")
    print(
        f"  project (mallopt, channels-last)    : {train_project:8.0f} samples/s -> ratio "
        f"{train_project / plain['train']:.2f}x"
    )
    if train_bf16 is not None:
        print(
            f"  project, bf16 autocast (precision auto here): {train_bf16:8.0f} samples/s -> ratio "
            f"{train_bf16 / plain['train']:.2f}x, {train_bf16 / train_project:.2f}x the fp32 project path"
        )
    else:
        print("  bf16 autocast: not measured (this CPU has no native bf16; precision 'auto' trains in fp32)")
    if args.bundle and args.dataset:
        agreement(args.bundle, args.dataset)


if __name__ == "__main__":
    main()
