"""``xfuzzy evaluate``, ``xfuzzy simplify`` and ``xfuzzy sweep``: a saved controller measured, simplified
and checked in the closed loop, and many trained and measured at once; each verb's parser beside its
handler."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reports.tables import interpretability_line
from xfuzzy.cli.common import (
    UsageError,
    add_cluster_flags,
    add_precision_flag,
    add_run_flags,
    config_default,
    count,
    dask_client,
    guard_out,
    loaded_controller,
    number_between,
    positive,
    prepare_out,
    world_arg,
)
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.explain.load import bundle_kind

# --- xfuzzy evaluate ------------------------------------------------------------------------------


def add_evaluate(sub: Any) -> None:
    """Add ``xfuzzy evaluate`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser("evaluate", help="drive a saved controller (or the map-aware teacher) in a world and measure it")
    add_run_flags(p, None)
    p.add_argument("bundle", nargs="?", help="controller bundle (or a training folder with bundle/)")
    p.add_argument(
        "--teacher",
        action="store_true",
        help="drive the map-aware teacher (xfuzzy.control.teacher) instead of a bundle: the same metrics.json",
    )
    p.add_argument("--world", default="train")
    p.add_argument("--steps", type=positive("--steps"), **config_default(EvalConfig, "max_steps", "steps per episode"))
    p.add_argument(
        "--starts",
        type=count("--starts"),
        **config_default(EvalConfig, "n_starts", "start poses (0: all of the world's)"),
    )
    p.add_argument(
        "--held-out",
        type=count("--held-out"),
        **config_default(
            EvalConfig,
            "held_out",
            f"more random start poses beside the walls, drawn from --seed + {HELD_OUT_SEED_OFFSET} "
            "(training draws from --seed)",
        ),
    )
    add_precision_flag(p)
    p.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Drive the bundle ``xfuzzy evaluate`` names, write its evaluation and update its model card.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    from xfuzzy.control.evaluate import evaluate, write_evaluation
    from xfuzzy.modelcard import refresh_quietly

    if args.teacher or args.bundle is None:
        return _evaluate_teacher(args)
    world = world_arg(args.world)
    loaded = loaded_controller(args.bundle, args.precision)
    label = loaded.label
    out = prepare_out(args.out, args.force)
    config = EvalConfig(
        max_steps=args.steps,
        n_starts=args.starts,
        held_out=args.held_out,
        held_out_seed=args.seed + HELD_OUT_SEED_OFFSET,
        rollout=RolloutConfig(sim=loaded.sim),  # a hybrid's images come from its own camera
    )
    summary, res = evaluate(loaded.controller, world, loaded.source, config)
    write_evaluation(summary, res, world, out, label)
    m = summary["mean"]
    held = f", {summary['survived_held_out']}/{summary['held_out_starts']} held out" if args.held_out else ""
    print(
        f"{label} in '{world.name}': survived {summary['survived']}/{summary['starts']} starts{held} "
        f"(collisions {summary['collisions']}, lost the wall {summary['lost_wall']}); mean steps {m['steps']:.0f}, "
        f"wall distance {m['wall_distance_mean']:.2f} +- {m['wall_distance_std']:.2f} m, "
        f"{m['distance_along_wall']:.1f} m along the wall, {m['laps']:+.2f} laps"
    )
    assert summary["interpretability"] is not None  # a rule base's evaluation measures its rules
    print(interpretability_line(summary["interpretability"]))
    print(f"wrote {out / 'metrics.json'}, {out / 'trajectory.json'}, {out / 'trajectory.png'}")
    cards, problem = refresh_quietly(args.bundle, evaluation=out)  # the bundle's README.md gains this evaluation
    print(f"updated the model card {cards[0]}" if cards else f"model card not updated: {problem}")
    return 0


def _evaluate_teacher(args: argparse.Namespace) -> int:
    """``xfuzzy evaluate --teacher``: the teacher driven from the same starts a bundle would be."""
    from xfuzzy.control.evaluate import write_evaluation
    from xfuzzy.control.teacher import Teacher, evaluate_teacher

    if not args.teacher:
        raise UsageError("evaluate: name a bundle, or --teacher to drive the map-aware teacher")
    if args.bundle is not None:
        raise UsageError(f"evaluate --teacher drives the teacher; drop the bundle {args.bundle!r} (or --teacher)")
    world = world_arg(args.world)
    config = EvalConfig(
        max_steps=args.steps,
        n_starts=args.starts,
        held_out=args.held_out,
        held_out_seed=args.seed + HELD_OUT_SEED_OFFSET,
    )
    try:
        teacher = Teacher(world)  # a world the teacher cannot follow is refused before anything is written
    except ValueError as e:
        raise UsageError(f"--teacher: {e}") from None
    out = prepare_out(args.out, args.force)
    summary, res = evaluate_teacher(teacher, config)
    write_evaluation(summary, res, world, out, "teacher")
    m = summary["mean"]
    print(
        f"teacher in '{world.name}': survived {summary['survived']}/{summary['starts']} starts, followed the wall "
        f"on {summary['followed']} (collisions {summary['collisions']}, lost the wall {summary['lost_wall']}); "
        f"following share {m['following_share']:.2f}, {m['distance_along_wall']:.1f} m along the wall"
    )
    print(f"wrote {out / 'metrics.json'}, {out / 'trajectory.json'}, {out / 'trajectory.png'}")
    return 0


# --- xfuzzy simplify ------------------------------------------------------------------------------


def add_simplify(sub: Any) -> None:
    """Add ``xfuzzy simplify`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    from xfuzzy.fuzzy.simplify import MERGE_JACCARD

    p = sub.add_parser(
        "simplify",
        help="drop the rules that decide nothing, merge near-identical terms, refit; checked in the closed loop",
        description="Simplify a controller's rules on its own evaluation steps in its training worlds, drive the "
        "full and the simplified one from the same starts in every world, and write the simplified one as a "
        "bundle of the same kind whose model card says what was removed and how both drove.",
    )
    add_run_flags(p, None)
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.add_argument(
        "--world",
        action="append",
        help="world to check the simplified controller in (repeat; default: the training worlds and the unseen ones)",
    )
    p.add_argument("--steps", type=positive("--steps"), **config_default(EvalConfig, "max_steps", "steps per episode"))
    p.add_argument(
        "--held-out",
        type=count("--held-out"),
        default=4,
        help=f"random start poses per world beside the file's, drawn from --seed + {HELD_OUT_SEED_OFFSET} (default 4)",
    )
    p.add_argument(
        "--min-share",
        type=number_between("--min-share", 0.0, 0.99),
        default=0.0,
        help="remove the rules that are the strongest on at most this share of the visited inputs (default 0)",
    )
    jaccard = f"merge terms of one input at least this similar (default {MERGE_JACCARD:g}; above 1: none)"
    p.add_argument("--jaccard", type=number_between("--jaccard", 0.01, 2.0), default=MERGE_JACCARD, help=jaccard)
    p.add_argument("--no-refit", action="store_true", help="keep the consequents of the kept rules as they are")
    p.set_defaults(func=cmd_simplify)


def cmd_simplify(args: argparse.Namespace) -> int:
    """Simplify the bundle ``xfuzzy simplify`` names, check it in the closed loop and write it as a bundle.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    from xfuzzy.bundle import load_bundle, read_model_json
    from xfuzzy.control.evaluate import evaluate
    from xfuzzy.control.simplify import check_simplified, save_simplified, trained_worlds
    from xfuzzy.modelcard import write_model_card
    from xfuzzy.pipeline import UNSEEN

    folder, kind = bundle_kind(args.bundle, ("tsk", "hybrid"), "has no fuzzy rules to simplify")
    loaded = loaded_controller(folder)
    tsk, source = loaded.controller, loaded.source
    found = read_model_json(folder / "fnn" if kind == "hybrid" else folder).get("metadata")
    metadata: dict[str, Any] = found if isinstance(found, dict) else {}
    trained = trained_worlds(metadata)
    names = args.world or [*trained, *(u for u in UNSEEN if u not in trained)]
    worlds = {n: world_arg(n) for n in dict.fromkeys([*trained, *names])}
    if Path(args.out).resolve() == folder.resolve():
        raise UsageError(f"--out {args.out}: the simplified bundle must not replace the one it comes from")
    guard_out(Path(args.out), args.force, ours=lambda p: (p / "model.json").exists())
    config = EvalConfig(
        max_steps=args.steps,
        held_out=args.held_out,
        held_out_seed=args.seed + HELD_OUT_SEED_OFFSET,
        rollout=RolloutConfig(sim=loaded.sim),
    )
    full = {}
    for name, world in worlds.items():
        summary, roll = evaluate(tsk, world, source, config)
        full[name] = (world, summary, roll)
    check = check_simplified(
        tsk, source, full, trained, config, min_share=args.min_share, jaccard=args.jaccard, refit=not args.no_refit
    )
    out = save_simplified(check, load_bundle(folder, kind=kind), args.out, metadata, str(folder))
    _print_simplified(loaded.label, tsk, check)
    verdict = "drives as well" if check.drives_as_well else "does NOT drive as well (it loses starts)"
    print(f"the simplified controller {verdict}; wrote {out}; model card {write_model_card(out)}")
    return 0


def _print_simplified(label: str, tsk: Any, check: Any) -> None:
    """Print what ``xfuzzy simplify`` removed, each step it tried, and how both controllers drove in each world."""
    from xfuzzy.fuzzy.interpretability import distinguishability

    s = check.simplification
    d0, d1 = distinguishability(tsk)["max"], distinguishability(s.tsk)["max"]
    print(
        f"{label}: {len(s.kept_rules)} of {tsk.n_rules} rules kept (removed {s.removed_rules or 'none'}), "
        f"merged terms {s.merged_terms or 'none'}, consequents {'refitted' if s.refitted else 'kept'} "
        f"(RMS {s.rms_after:.3f} rad/s against the full controller on its visited inputs); "
        f"distinguishability {d0:.2f} -> {d1:.2f}"
    )
    for t in check.tried:
        kept = "kept" if t["keeps_survival_in_training_worlds"] else "loses starts in a training world"
        print(f"  tried {t['step']} ({t['rules_after']} rules): {kept}")
    for name in check.before:
        b, a = check.before[name], check.after[name]
        print(f"  {name}: survived {b['survived']}/{b['starts']} -> {a['survived']}/{a['starts']}")


# --- xfuzzy sweep ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepSettings:
    """The budget of each run of ``xfuzzy sweep`` (a small one: a sweep trains seeds x worlds x inputs).

    Its episode of evaluation is ``EvalConfig.max_steps``; every other setting is the config's.
    """

    particles: int = 20  # swarm size (PSOConfig.n_particles)
    generations: int = 10  # generations (PSOConfig.n_generations)
    steps: int = 1000  # steps per training episode (RolloutConfig.max_steps)
    starts: int = 1  # the world file's start poses per particle (RolloutConfig.n_starts)


#: The seeds, worlds and input kinds a sweep covers unless told.
SWEEP_SEEDS = (0, 1, 2)
SWEEP_WORLDS = ("train",)
SWEEP_INPUTS = ("lidar",)


def _listed(values: tuple[Any, ...], what: str) -> dict[str, Any]:
    """``default=`` and ``help=`` of a flag that takes a list, ``values`` unless told."""
    return {"default": list(values), "help": f"{what} (default {' '.join(map(str, values))})"}


def add_sweep(sub: Any) -> None:
    """Add ``xfuzzy sweep`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser("sweep", help="train and evaluate over seeds x worlds x input kinds; a results table")
    add_run_flags(p, None)
    p.add_argument("--seeds", type=int, nargs="+", **_listed(SWEEP_SEEDS, "seeds, one training run each"))
    p.add_argument("--worlds", nargs="+", **_listed(SWEEP_WORLDS, "worlds to train in"))
    p.add_argument("--inputs", nargs="+", choices=["lidar", "cnn"], **_listed(SWEEP_INPUTS, "input kinds"))
    p.add_argument("--cnn", help="CNN bundle for the cnn inputs")
    for flag, what in (
        ("particles", "swarm size"),
        ("generations", "generations"),
        ("steps", "steps per training episode"),
        ("starts", "start poses per particle"),
    ):
        p.add_argument(f"--{flag}", type=positive(f"--{flag}"), **config_default(SweepSettings, flag, what))
    p.add_argument(
        "--eval-steps",
        type=positive("--eval-steps"),
        **config_default(EvalConfig, "max_steps", "steps per evaluation episode"),
    )
    add_cluster_flags(p)
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    """Train and evaluate every seed x world x input kind ``xfuzzy sweep`` asks for; write the table.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    from xfuzzy.bundle import write_json_atomic
    from xfuzzy.control.distributed import sweep, sweep_markdown

    for w in args.worlds:
        world_arg(w)  # fail early on a bad world
    if "cnn" in args.inputs and not args.cnn:
        raise UsageError("--inputs cnn needs --cnn CNN_BUNDLE")
    cnn = str(bundle_kind(args.cnn, ("cnn",), "is not a CNN", "--cnn")[0]) if args.cnn else None
    out = prepare_out(args.out, args.force)
    settings = {
        "particles": args.particles,
        "generations": args.generations,
        "steps": args.steps,
        "starts": args.starts,
        "eval_steps": args.eval_steps,
        "cnn": cnn,
    }
    rows = sweep(args.seeds, args.worlds, args.inputs, out, settings, client=dask_client(args))
    write_json_atomic(out / "sweep.json", {"settings": settings, "rows": rows})
    table = sweep_markdown(rows)
    (out / "sweep.md").write_text(table)
    print(table)
    print(f"wrote {out / 'sweep.json'} and {out / 'sweep.md'}")
    return 0
