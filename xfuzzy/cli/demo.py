"""``xfuzzy demo``: the whole pipeline (:mod:`xfuzzy.pipeline`) into one run folder, or one per seed and
the seeds table; its parser beside its handler."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from xfuzzy.cli.common import (
    UsageError,
    add_camera_flags,
    add_run_flags,
    bars,
    camera_from_args,
    count,
    positive,
    prepare_out,
)
from xfuzzy.vision.config import PRECISIONS

#: The demo's flags that replace a preset field, each flag's dest being the field's name; left out
#: (``None``), the preset's value stays.
PRESET_FIELDS = (
    "images",
    "aggregate_images",
    "cnn_precision",
)


def add_demo(sub: Any) -> None:
    """Add ``xfuzzy demo`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser("demo", help="the whole pipeline on small defaults, ending in an HTML report")
    add_run_flags(p, "runs/demo")
    p.add_argument(
        "--preset",
        default="default",
        help="quick (about 2 min), default (about 10 min on 2 cores), full (the hybrid's budget equal to the "
        "baseline's, longer) or paper",
    )
    p.add_argument("--quick", dest="preset", action="store_const", const="quick", help="same as --preset quick")
    p.add_argument("--paper", dest="preset", action="store_const", const="paper", help="same as --preset paper")
    p.add_argument("--full", dest="preset", action="store_const", const="full", help="same as --preset full")
    p.add_argument(
        "--seeds",
        default=None,
        help="run the whole demo once per seed (e.g. 0-4 or 0,2,5) into OUT/seed<S>/ and write OUT/seeds.md and "
        "OUT/seeds.json: mean, spread and worst seed of every figure (instead of --seed)",
    )
    p.add_argument(
        "--hybrid-init",
        choices=("baseline", "scratch"),
        help="hybrid swarms start from the lidar baseline's rules or from scratch (the paper's; default: preset's)",
    )
    p.add_argument(
        "--train-worlds",
        metavar="WORLDS",
        help="the worlds the CNNs' data and both FNNs' training come from, comma-separated: shipped names, world "
        "files, random_<seed>, and generated:N for N generated worlds of the run's seed (kept apart from the "
        "evaluation's); e.g. generated:4 or train,train_cross,generated:4 (default: the preset's)",
    )
    add_camera_flags(p, preset=True)
    p.add_argument(
        "--cnn-precision",
        choices=PRECISIONS,
        help="the CNNs' training arithmetic: auto (bf16 autocast where the CPU has native bf16, else fp32), "
        "fp32 or bf16; the hybrids' CNNs then run in it too (default: the preset's, fp32)",
    )
    p.add_argument(
        "--images",
        type=positive("--images"),
        help="frames of the scripted data set the CNNs learn from (default: the preset's, 12000 for default)",
    )
    p.add_argument(
        "--aggregate-images",
        type=count("--aggregate-images"),
        help="frames collected along the baseline's trajectories for the CNNs' fine-tuning "
        "(0: no data aggregation; default: the preset's, 4000 for default)",
    )
    p.set_defaults(func=cmd_demo)


def _preset(args: argparse.Namespace) -> Any:
    """The preset ``--preset`` names with the fields the flags replace (refused in one line)."""
    from xfuzzy.pipeline import PRESETS, preset_by_name

    overrides: dict[str, Any] = {f: getattr(args, f) for f in PRESET_FIELDS if getattr(args, f) is not None}
    if args.preset in PRESETS:  # an unknown name is refused by preset_by_name
        camera = camera_from_args(args, PRESETS[args.preset].camera)
        if camera != PRESETS[args.preset].camera:
            overrides["camera"] = camera
    if args.hybrid_init:
        overrides["hybrid_from_baseline"] = args.hybrid_init == "baseline"
    if args.train_worlds is not None:
        overrides["train_worlds"] = _train_worlds(args.train_worlds)
    try:
        return preset_by_name(args.preset, **overrides)
    except ValueError as e:
        raise UsageError(str(e)) from None


def _train_worlds(text: str) -> tuple[str, ...]:
    """``--train-worlds``: the entries, each a world ``load_world`` finds or ``generated:N`` (refused in one line)."""
    from sim2d import WorldError, load_world
    from xfuzzy.pipeline.presets import GENERATED_TOKEN

    entries = tuple(e.strip() for e in text.split(",") if e.strip())
    if not entries:
        raise UsageError(f"--train-worlds: expected world names or generated:N, got {text!r}")
    for entry in entries:
        if entry.startswith("generated"):
            found = GENERATED_TOKEN.fullmatch(entry)
            if found is None or not 1 <= int(found.group(1)) <= 100:
                raise UsageError(f"--train-worlds: expected generated:N with N from 1 to 100, got {entry!r}")
            continue
        try:
            load_world(entry)
        except WorldError as e:
            raise UsageError(f"--train-worlds: {e}") from None
    return entries


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo ``xfuzzy demo`` asks for (once, or once per ``--seeds`` seed) and print its tables.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    from reports.tables import evaluation_markdown
    from xfuzzy.pipeline import run_demo  # looked up at call time (the tests replace it)
    from xfuzzy.vision.inference import configure_allocator

    configure_allocator()  # process-wide (mallopt): the command's choice, never a library call's
    preset = _preset(args)
    out = prepare_out(args.out, args.force)
    if args.seeds is not None:
        return _demo_seeds(args, preset, out)
    summary = run_demo(out, preset, seed=args.seed, progress=bars(args), log=lambda m: print(m, flush=True))
    print()
    print(evaluation_markdown(summary["evaluation"]))
    print(f"stages (s): {summary['timings_s']}")
    print(f"total {summary['total_s']:.0f} s; report: {summary['report']}")
    return 0


def _demo_seeds(args: argparse.Namespace, preset: Any, out: Path) -> int:
    """``xfuzzy demo --seeds``: one run per seed (a finished one is kept), then the seeds table."""
    from reports.tables import seeds_markdown
    from xfuzzy.fsio import write_json_atomic
    from xfuzzy.pipeline import parse_seeds, run_demo, seeds_summary

    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as e:
        raise UsageError(str(e)) from None
    folders = []
    for seed in seeds:
        folder = out / f"seed{seed}"
        done = folder / "summary.json"
        if done.exists() and json.loads(done.read_text()).get("preset") == preset.name:
            print(f"seed {seed}: {folder} is finished; kept", flush=True)
        else:
            print(f"seed {seed}: running the {preset.name} demo into {folder}", flush=True)
            run_demo(
                prepare_out(folder, args.force),
                preset,
                seed=seed,
                progress=bars(args),
                log=lambda m: print(m, flush=True),
            )
        folders.append(folder)
    summary = seeds_summary(folders)
    write_json_atomic(out / "seeds.json", summary)
    (out / "seeds.md").write_text(seeds_markdown(summary))
    print(seeds_markdown(summary))
    print(f"wrote {out / 'seeds.md'} and {out / 'seeds.json'}")
    return 0
