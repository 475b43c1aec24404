"""``xfuzzy train-fnn --teach``: the rule base taught by DAgger from the map-aware teacher
(:mod:`xfuzzy.control.distill`), its flags and its handler."""

from __future__ import annotations

import argparse
from typing import Any

from xfuzzy.cli.common import UsageError, count, positive, prepare_out


def add_teach_flags(p: argparse.ArgumentParser) -> None:
    """Add ``--teach`` and the taught rule base's shape to ``xfuzzy train-fnn``'s parser ``p``."""
    teach = p.add_argument_group("teaching (--teach: DAgger from the map-aware teacher instead of the swarm)")
    teach.add_argument(
        "--teach",
        action="store_true",
        help="teach the rules (xfuzzy.control.distill): the teacher drives, then the student, the teacher labels",
    )
    teach.add_argument("--rules", type=positive("--rules"), help="rules of the taught base (default DistillConfig's)")
    teach.add_argument("--order", type=int, choices=(0, 1), help="0: constant consequents; 1: first order (default)")
    teach.add_argument("--iterations", type=count("--iterations"), help="DAgger rounds (default DistillConfig's)")


def teach(args: argparse.Namespace, worlds: list[Any], inputs: tuple[Any, Any, Any]) -> int:
    """``xfuzzy train-fnn --teach``: the rule base taught by DAgger, written as a bundle with ``teaching.json``.

    Args:
        args: the parsed command line.
        worlds: the training worlds.
        inputs: :func:`xfuzzy.cli.train.input_source`'s (source, packaging, camera).

    Returns:
        The exit code, 0.
    """
    from dataclasses import asdict, replace

    from sim2d import SimConfig
    from xfuzzy.bundle import save_bundle, write_json_atomic
    from xfuzzy.control.distill import DistillConfig, distill
    from xfuzzy.modelcard import write_model_card

    if args.init or args.resume:
        raise UsageError("--teach starts from the teacher: drop --init and --resume")
    source, package, camera = inputs
    settings = {k: getattr(args, k) for k in ("rules", "order", "iterations") if getattr(args, k) is not None}
    try:
        cfg = replace(DistillConfig(seed=args.seed), **settings)
    except ValueError as e:
        raise UsageError(str(e)) from None
    out = prepare_out(args.out, args.force)
    taught = distill(worlds, source, cfg, SimConfig(camera=camera))
    record = {
        "method": "DAgger from the map-aware teacher (xfuzzy.control.distill)",
        "worlds": [w.name for w in worlds],
        "inputs": source.name,
        "config": asdict(cfg),
        "rounds": taught.rounds,
    }
    write_json_atomic(out / "teaching.json", record)
    meta = {"taught": {k: record[k] for k in ("method", "worlds", "inputs")} | {"order": cfg.order, "rules": cfg.rules}}
    save_bundle(taught.tsk if package is None else package(taught.tsk), out / "bundle", metadata=meta)
    last = taught.rounds[-1]
    print(
        f"taught {source.name} FNN ({cfg.rules} rules, order {cfg.order}) in '{'+'.join(w.name for w in worlds)}': "
        f"{len(taught.labels)} labelled states over {len(taught.rounds)} rounds, rms {last['rms']:.3f} rad/s "
        f"({last['rms_hard_turns']:.3f} on the hard turns)"
    )
    print(f"wrote {out / 'bundle'} and {out / 'teaching.json'}; model card {write_model_card(out / 'bundle')}")
    return 0
