"""The ``xfuzzy`` command line.

Every command takes ``--seed`` and ``--out``, shows progress bars on long work (not when the output
is not a terminal, or with ``--quiet``), exits 0 on success and 2 on bad usage or input with a
one-line reason (no traceback for user errors). The same seed on the same machine gives the same
results.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from sim2d import World, WorldError, load_world
from xfuzzy.bundle import BundleError
from xfuzzy.vision.dataset import DatasetError

MARKER = ".xfuzzy"
SELECTION_RULE = "see training.json (selection_rule, verification)"


class UsageError(ValueError):
    """A user error: reported as one line, exit code 2."""


def prepare_out(path: str | Path, force: bool) -> Path:
    """Create an output folder, refusing a non-empty folder that is not one of ours without ``force``."""
    out = Path(path)
    _guard_out(out, force, ours=lambda p: (p / MARKER).exists())
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("created by xfuzzy\n")
    return out


def _guard_out(out: Path, force: bool, ours: Callable[[Path], bool]) -> None:
    """Refuse a non-empty output folder that is not one of ours (by ``ours``) unless ``force``."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not ours(out) and not force:
        raise UsageError(f"--out {out}: a non-empty folder that xfuzzy did not create; pass --force to use it")


def _world(name: str) -> World:
    return load_world(name)


def _progress(args: argparse.Namespace, total: int, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=args.quiet or not sys.stderr.isatty(), leave=False)


def _integer(name: str, least: int, wanted: str) -> Callable[[str], int]:
    """An argparse type for an integer of at least ``least`` (``wanted`` says so in the error)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected an integer, got {text!r}") from None
        if v < least:
            raise argparse.ArgumentTypeError(f"{name}: expected {wanted}, got {v}")
        return v

    return parse


def _positive(name: str) -> Callable[[str], int]:
    return _integer(name, 1, "a positive integer")


def _count(name: str) -> Callable[[str], int]:
    """An argparse type for a count of 0 or more."""
    return _integer(name, 0, "0 or more")


# ------------------------------------------------------------------------------------------ commands
def cmd_train_fnn(args: argparse.Namespace) -> int:
    from sim2d import SimConfig
    from xfuzzy.control.objectives import InterpretabilityPressure
    from xfuzzy.control.rollout import RolloutConfig
    from xfuzzy.control.train import FNNTrainConfig, train_fnn
    from xfuzzy.optim.movbpso import PSOConfig

    world = _world(args.world)
    source, package, camera = _input_source(args)
    initial = _load_init(args.init) if args.init else None
    out = prepare_out(args.out, args.force)
    cfg = FNNTrainConfig(
        pso=PSOConfig(n_particles=args.particles, n_generations=args.generations),
        rollout=RolloutConfig(
            max_steps=args.steps,
            n_starts=args.starts,
            random_starts=args.random_starts,
            start_seed=args.seed,
            sim=SimConfig(camera=camera),
            pressure=InterpretabilityPressure(enabled=not args.no_pressure),
        ),
        input_mode=args.input_mode,
        verify_steps=args.verify_steps,
    )
    problem = None
    client = _client(args)
    if client is not None:
        from xfuzzy.control.distributed import DistributedProblem, SourceSpec

        spec = SourceSpec("lidar") if args.inputs == "lidar" else SourceSpec("cnn", str(_bundle_folder(args.cnn)))
        problem = DistributedProblem(world, client, spec, cfg.rollout, input_range=cfg.input_range)
    bar = _progress(args, args.generations + 1, f"train-fnn ({source.name})")

    def tick(info: Any) -> None:
        bar.update(1)
        bar.set_postfix(s_metric=f"{info.history.s_metric[-1]:.4f}", archive=len(info.archive))

    summary = train_fnn(
        world,
        out,
        config=cfg,
        source=source,
        seed=args.seed,
        resume=args.resume,
        initial=initial,
        progress=tick,
        package=package,
        problem=problem,
        metadata={"initialised_from": str(args.init)} if args.init else None,
    )
    bar.close()
    ok = sum(c["survived_all"] for c in summary["verification"])
    chosen = summary["chosen"]["archive_index"]
    steps = next(c["steps"] for c in summary["verification"] if c["archive_index"] == chosen)
    print(
        f"trained {source.name} FNN in '{world.name}' in {summary['train_seconds']:.1f} s: "
        f"s-metric {summary['final_s_metric']:.4f}, {ok}/{len(summary['verification'])} verified candidates "
        f"survive every start; chosen survives {min(steps)}..{max(steps)} of {cfg.verify_steps} steps"
    )
    from xfuzzy.modelcard import write_model_card

    print(f"wrote {out / 'bundle'} and {out / 'training.json'}; model card {write_model_card(out / 'bundle')}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from sim2d import SimConfig
    from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate, write_evaluation
    from xfuzzy.control.rollout import RolloutConfig

    world = _world(args.world)
    controller, source, label, camera = _load_controller(args.bundle)
    out = prepare_out(args.out, args.force)
    rollout = RolloutConfig(sim=SimConfig(camera=camera))  # a hybrid's images come from its own camera
    config = EvalConfig(
        max_steps=args.steps,
        n_starts=args.starts,
        held_out=args.held_out,
        held_out_seed=args.seed + HELD_OUT_SEED_OFFSET,
        rollout=rollout,
    )
    summary, res = evaluate(controller, world, source, config)
    write_evaluation(summary, res, world, out, label)
    m = summary["mean"]
    held = f", {summary['survived_held_out']}/{summary['held_out_starts']} held out" if args.held_out else ""
    print(
        f"{label} in '{world.name}': survived {summary['survived']}/{summary['starts']} starts{held} "
        f"(collisions {summary['collisions']}, lost the wall {summary['lost_wall']}); mean steps {m['steps']:.0f}, "
        f"wall distance {m['wall_distance_mean']:.2f} +- {m['wall_distance_std']:.2f} m, "
        f"{m['distance_along_wall']:.1f} m along the wall, {m['laps']:+.2f} laps"
    )
    print(interpretability_line(summary["interpretability"]))
    print(f"wrote {out / 'metrics.json'}, {out / 'trajectory.json'}, {out / 'trajectory.png'}")
    from xfuzzy.modelcard import refresh_quietly

    cards, problem = refresh_quietly(args.bundle, evaluation=out)  # the bundle's README.md gains this evaluation
    print(f"updated the model card {cards[0]}" if cards else f"model card not updated: {problem}")
    return 0


def interpretability_line(i: dict[str, Any]) -> str:
    """One line of the interpretability measures of an evaluation (``xfuzzy.fuzzy.interpretability``)."""
    cov = i["coverage"]
    d = i["distinguishability"]
    return (
        f"interpretability: coverage {cov['0.1']:.3f} (eps 0.1) / {cov['0.5']:.3f} (eps 0.5) of "
        f"{i['steps']} visited inputs; {i['rules_used']} rules used (>= 1% of decisions); steering swings "
        f"across +-0.1 rad/s on {i['swing_rate_mean']:.1%} of steps (worst run {i['swing_rate_max']:.1%}), "
        f"mean |change| {i['mean_abs_change_mean']:.3f} rad/s per step (worst {i['mean_abs_change_max']:.3f}); "
        f"distinguishability (max Jaccard) {d['max']:.2f}"
    )


def cmd_collect(args: argparse.Namespace) -> int:
    from xfuzzy.vision.dataset import collect_dataset
    from xfuzzy.vision.driving import CollectSettings

    worlds = [_world(w) for w in (args.world or ["train"])]
    out = Path(args.out)
    _guard_out(out, args.force, ours=lambda p: (p / "manifest.json").exists() or (p / "parts").exists())
    drivers = [_driver(path) for path in args.controller or []]
    share = args.controller_share if args.controller_share is not None else (0.5 if drivers else 0.0)
    try:
        base = CollectSettings()
        rest = 1.0 - share
        settings = CollectSettings(
            robots=args.robots,
            episode_steps=args.episode_steps,
            follow=base.follow * rest,
            restart=base.restart * rest,
            drift=base.drift * rest,
            controller=share,
            appearance=args.appearance,
        )
        manifest = collect_dataset(
            worlds,
            args.n,
            out,
            seed=args.seed,
            settings=settings,
            drivers=drivers,
            resume=args.resume,
            overwrite=not args.resume,
            progress=_bars(args),
        )
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.masks:
        from xfuzzy.explain.groundtruth import write_masks

        print(f"wrote the evidence masks {write_masks(out)}")
    counts = manifest.get("counts", {})
    names = "', '".join(w.name for w in worlds)
    print(f"collected {manifest.get('n', args.n)} frames in '{names}' ({counts}); wrote {out}")
    return 0


def _driver(path: str) -> Any:
    """A controller bundle as a driver of data collection (``xfuzzy collect --controller``)."""
    import hashlib

    from xfuzzy.vision.driving import ControllerDriver

    tsk, source, label, camera = _load_controller(path)
    h = hashlib.sha256()
    folder = _bundle_folder(path)
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(folder)).encode())
        h.update(f.read_bytes())
    return ControllerDriver(tsk, source, f"{label} ({folder})", identity=h.hexdigest(), camera=camera)


def _share(name: str) -> Callable[[str], float]:
    """An argparse type for a share in [0, 1]."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number in [0, 1], got {text!r}") from None
        if not 0.0 <= v <= 1.0:
            raise argparse.ArgumentTypeError(f"{name}: expected a number in [0, 1], got {v}")
        return v

    return parse


def cmd_train_cnn(args: argparse.Namespace) -> int:
    import tempfile

    from xfuzzy.vision.aggregate import merge_datasets
    from xfuzzy.vision.inference import configure_allocator
    from xfuzzy.vision.train import describe, train_cnn

    configure_allocator()
    for d in args.dataset:
        _refuse_pickle(d)
        if not (Path(d) / "manifest.json").exists():
            raise UsageError(f"--dataset {d}: no manifest.json (make one with xfuzzy collect)")
    out = Path(args.out)
    _guard_out(out, args.force, ours=lambda p: (p / "model.json").exists() or (p / "checkpoint").exists())
    init = _load_cnn(args.init, "--init") if args.init else None
    with tempfile.TemporaryDirectory(prefix="xfuzzy-merged-") as tmp:
        dataset = args.dataset[0]
        if len(args.dataset) > 1:  # aggregated data: one data set of all (each frame keeps its split)
            dataset = str(Path(tmp) / "merged")
            try:
                merge_datasets(args.dataset, dataset)
            except ValueError as e:
                raise UsageError(str(e)) from None
        try:
            res = train_cnn(
                dataset,
                args.kind,
                out,
                seed=args.seed,
                epochs=args.epochs,
                batch_size=args.batch_size,
                lr=args.lr,
                resume=args.resume,
                progress=_bars(args),
                init=init,
            )
        except ValueError as e:
            raise UsageError(str(e)) from None
    from xfuzzy.modelcard import write_model_card

    print(describe(res.metrics))
    print(f"wrote {out}; model card {write_model_card(out)}")
    return 0


def cmd_explain(args: argparse.Namespace) -> int:
    from xfuzzy.explain_report import explain
    from xfuzzy.vision.inference import configure_allocator

    configure_allocator()
    target = Path(args.target)
    _refuse_pickle(target)
    if not target.exists():
        raise UsageError(f"{target}: no such bundle or run folder")
    # default: next to the model: RUN/report for a run folder, BUNDLE/report for a bundle (travels with it)
    run = (target / "config.json").exists() and not (target / "model.json").exists()
    out = Path(args.out) if args.out else (target if run else _bundle_folder(target)) / "report"
    if out.exists() and any(out.iterdir()) and not (out / "index.html").exists() and not args.force:
        raise UsageError(f"--out {out}: a non-empty folder that is not a report; pass --force to replace it")
    try:
        index = explain(
            target,
            out,
            world=args.world,
            n_images=args.images,
            stride=args.stride,
            timeline_steps=args.timeline_steps,
            seed=args.seed,
        )
    except ValueError as e:
        raise UsageError(str(e)) from None
    from xfuzzy.modelcard import refresh_quietly

    cards, problem = refresh_quietly(target, report=index)  # every card the target names links the report
    print(f"wrote {index}")
    print(f"open in a browser: {Path(index).resolve()}")
    print("updated the model card " + ", ".join(map(str, cards)) if cards else f"model card not updated: {problem}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from xfuzzy.pipeline import evaluation_markdown, preset_by_name, run_demo
    from xfuzzy.vision.inference import configure_allocator

    configure_allocator()  # process-wide (mallopt): the command's choice, never a library call's

    try:
        preset = preset_by_name(args.preset)
    except ValueError as e:
        raise UsageError(str(e)) from None
    out = prepare_out(args.out, args.force)
    if args.hybrid_from_baseline:
        preset = replace(preset, hybrid_from_baseline=True)
    summary = run_demo(out, preset, seed=args.seed, progress=_bars(args), log=lambda m: print(m, flush=True))
    print()
    print(evaluation_markdown(summary["evaluation"]))
    print(f"stages (s): {summary['timings_s']}")
    print(f"total {summary['total_s']:.0f} s; report: {summary['report']}")
    return 0


def _bars(args: argparse.Namespace) -> bool:
    return not args.quiet and sys.stderr.isatty()


def cmd_sweep(args: argparse.Namespace) -> int:
    from xfuzzy.bundle import write_json_atomic
    from xfuzzy.control.distributed import sweep, sweep_markdown

    for w in args.worlds:
        _world(w)  # fail early on a bad world
    if "cnn" in args.inputs and not args.cnn:
        raise UsageError("--inputs cnn needs --cnn CNN_BUNDLE")
    cnn = str(_bundle_kind(args.cnn, ("cnn",), "is not a CNN", "--cnn")[0]) if args.cnn else None
    out = prepare_out(args.out, args.force)
    settings = {
        "particles": args.particles,
        "generations": args.generations,
        "steps": args.steps,
        "starts": args.starts,
        "eval_steps": args.eval_steps,
        "cnn": cnn,
    }
    rows = sweep(args.seeds, args.worlds, args.inputs, out, settings, client=_client(args))
    write_json_atomic(out / "sweep.json", {"settings": settings, "rows": rows})
    table = sweep_markdown(rows)
    (out / "sweep.md").write_text(table)
    print(table)
    print(f"wrote {out / 'sweep.json'} and {out / 'sweep.md'}")
    return 0


def _client(args: argparse.Namespace) -> Any:
    from xfuzzy.control.distributed import connect

    try:
        return connect(getattr(args, "scheduler", None), getattr(args, "workers", None))
    except (ValueError, OSError) as e:
        raise UsageError(f"--scheduler/--workers: {e}") from None


def cmd_export(args: argparse.Namespace) -> int:
    from xfuzzy.fuzzy.export import to_fis, to_fll
    from xfuzzy.fuzzy.labels import rule_table

    folder, kind = _bundle_kind(args.bundle, ("tsk", "hybrid"), "has no fuzzy rules to export")
    tsk = _controller_tsk(folder, kind)
    out = prepare_out(args.out, args.force)
    if kind == "hybrid":
        print(f"exporting the FNN part of the hybrid bundle {folder} (fnn/); its CNN has no rules")
    (out / "rules.fll").write_text(to_fll(tsk, input_range=(0.0, 10.0)))
    (out / "rules.fis").write_text(to_fis(tsk, input_range=(0.0, 10.0)))
    table = rule_table(tsk)
    (out / "rules.md").write_text(table.to_markdown() + "\n")
    print(table.to_text())
    print(f"wrote {out / 'rules.fll'}, {out / 'rules.fis'}, {out / 'rules.md'}")
    return 0


# ------------------------------------------------------------------------------------------ loading
def _bundle_folder(path: str | Path) -> Path:
    """A bundle folder, or a training folder that holds one in ``bundle/``."""
    _refuse_pickle(path)
    p = Path(path)
    if (p / "model.json").exists():
        return p
    if (p / "bundle" / "model.json").exists():
        return p / "bundle"
    raise UsageError(f"{p}: not a bundle (no model.json) and no bundle/ inside")


def _bundle_kind(path: str | Path, kinds: Sequence[str], otherwise: str, flag: str = "") -> tuple[Path, str]:
    """(folder, kind) of the bundle at ``path``; a UsageError unless its kind is one of ``kinds``."""
    from xfuzzy.bundle import read_model_json

    folder = _bundle_folder(path)
    kind = str(read_model_json(folder)["kind"])
    if kind not in kinds:
        where = f"{flag} {folder}" if flag else str(folder)
        raise UsageError(f"{where}: a '{kind}' bundle {otherwise} (give a {' or '.join(kinds)} bundle)")
    return folder, kind


def _controller_tsk(folder: Path, kind: str) -> Any:
    """The TSK of a controller bundle of kind "tsk" or "hybrid" (its fnn/ part)."""
    from xfuzzy.bundle import load_bundle

    if kind == "hybrid":
        return load_bundle(folder, kind="hybrid").fnn
    return load_bundle(folder, kind="tsk")


def _load_controller(path: str | Path) -> tuple[Any, Any, str, Any]:
    """(controller, input source, label, camera) of a saved controller bundle."""
    from sim2d import CameraConfig
    from xfuzzy.bundle import load_bundle, read_model_json
    from xfuzzy.control.rollout import LidarInput

    folder, kind = _bundle_kind(path, ("tsk", "hybrid"), "is not a controller")
    if kind == "tsk":
        tsk = load_bundle(folder, kind="tsk")
        metadata = read_model_json(folder).get("metadata")
        inputs = metadata.get("inputs", "lidar") if isinstance(metadata, dict) else "lidar"
        if inputs != "lidar":
            raise UsageError(f"{folder}: a TSK trained on '{inputs}' inputs needs its hybrid bundle")
        return tsk, LidarInput(), "lidar FNN", CameraConfig()
    hybrid = load_bundle(folder, kind="hybrid")
    source = hybrid.source(_estimator(hybrid.cnn))
    return hybrid.fnn, source, f"hybrid FNN ({source.name})", hybrid.camera


def _load_init(path: str | Path) -> Any:
    """The TSK of a controller bundle (lidar or hybrid), to start training from."""
    return _controller_tsk(*_bundle_kind(path, ("tsk", "hybrid"), "is not a controller to start from", "--init"))


def _estimator(net: Any) -> Any:
    from xfuzzy.control.hybrid import torch_estimator

    return torch_estimator(net)


def _load_cnn(path: str | Path, flag: str = "--cnn") -> Any:
    from xfuzzy.bundle import load_bundle

    folder, _ = _bundle_kind(path, ("cnn",), "is not a CNN", flag)
    return load_bundle(folder, kind="cnn")


def _input_source(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(input source, packaging of the trained TSK, camera the images come from) for --inputs."""
    from sim2d import CameraConfig
    from xfuzzy.control.rollout import LidarInput

    if args.inputs == "lidar":
        if args.cnn:
            raise UsageError("--cnn is only used with --inputs cnn")
        return LidarInput(), None, CameraConfig()
    if not args.cnn:
        raise UsageError("--inputs cnn needs --cnn CNN_BUNDLE (from xfuzzy train-cnn)")
    from xfuzzy.control.hybrid import HybridController

    cnn = _load_cnn(args.cnn)
    camera = cnn.camera or CameraConfig()
    probe = HybridController(cnn=cnn, fnn=None, camera=camera)  # type: ignore[arg-type]
    source = probe.source(_estimator(cnn))

    def package(tsk: Any) -> Any:
        return HybridController(cnn=cnn, fnn=tsk, camera=camera, selection=SELECTION_RULE)

    return source, package, camera


PICKLE_SUFFIXES = {".pt", ".pth", ".pkl", ".pickle", ".ckpt", ".bin", ".joblib"}


def _refuse_pickle(path: str | Path) -> None:
    """Refuse a pickle (or torch.save zip) handed where a bundle or data folder is expected; it is never opened
    as anything but bytes."""
    p = Path(path)
    if not p.is_file():
        return
    with p.open("rb") as f:
        head = f.read(4)
    if p.suffix.lower() in PICKLE_SUFFIXES or head[:1] == b"\x80" or head == b"PK\x03\x04":
        raise UsageError(f"{p}: pickle files are never loaded (they can run code); give a bundle folder")


# ------------------------------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="xfuzzy", description="Explainable hybrid CNN + fuzzy wall-following robot.")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    def cluster(p: argparse.ArgumentParser) -> None:
        g = p.add_mutually_exclusive_group()
        g.add_argument("--scheduler", help="run on a Dask cluster: the scheduler's address (tcp://host:8786)")
        g.add_argument("--workers", type=_positive("--workers"), help="run on a local Dask cluster of N processes")

    def common(p: argparse.ArgumentParser, out: str | None) -> None:
        p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
        p.add_argument("--out", default=out, required=out is None, help="output folder")
        p.add_argument("--quiet", action="store_true", help="no progress bars")
        p.add_argument("--force", action="store_true", help="write into a non-empty folder xfuzzy did not create")

    p = sub.add_parser("train-fnn", help="train the fuzzy controller with MO-VBPSO")
    common(p, None)
    p.add_argument("--inputs", choices=["lidar", "cnn"], default="lidar", help="where S1..S4 come from")
    p.add_argument("--world", default="train", help="world name or file (default train)")
    p.add_argument("--particles", type=_positive("--particles"), default=50)
    p.add_argument("--generations", type=_positive("--generations"), default=200)
    p.add_argument("--steps", type=_positive("--steps"), default=2000, help="steps per training episode")
    p.add_argument("--starts", type=_positive("--starts"), default=1, help="start poses per particle")
    p.add_argument("--verify-steps", type=_positive("--verify-steps"), default=2000)
    p.add_argument("--cnn", help="CNN bundle for --inputs cnn")
    p.add_argument(
        "--init",
        help="a pretrained controller bundle whose rules seed one particle (default: from scratch); "
        "the bundle's model.json records it as metadata.initialised_from",
    )
    p.add_argument(
        "--input-mode",
        choices=["saturate", "sentinel"],
        default="saturate",
        help="saturate: inputs clamped to the lidar range, so out of range reads 3 m (default); "
        "sentinel: the paper's unclamped form (out of range reads 10)",
    )
    p.add_argument(
        "--random-starts",
        type=_count("--random-starts"),
        default=0,
        help="more start poses per particle, drawn beside the walls from --seed (default 0)",
    )
    p.add_argument(
        "--no-pressure",
        action="store_true",
        help="train on the paper's unscaled objectives (no interpretability pressure)",
    )
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    cluster(p)
    p.set_defaults(func=cmd_train_fnn)

    p = sub.add_parser("sweep", help="train and evaluate over seeds x worlds x input kinds; a results table")
    common(p, None)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--worlds", nargs="+", default=["train"])
    p.add_argument("--inputs", nargs="+", choices=["lidar", "cnn"], default=["lidar"])
    p.add_argument("--cnn", help="CNN bundle for the cnn inputs")
    p.add_argument("--particles", type=_positive("--particles"), default=20)
    p.add_argument("--generations", type=_positive("--generations"), default=10)
    p.add_argument("--steps", type=_positive("--steps"), default=1000)
    p.add_argument("--starts", type=_positive("--starts"), default=1)
    p.add_argument("--eval-steps", type=_positive("--eval-steps"), default=2000)
    cluster(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("evaluate", help="drive a saved controller in a world and measure it")
    common(p, None)
    p.add_argument("bundle", help="controller bundle (or a training folder with bundle/)")
    p.add_argument("--world", default="train")
    p.add_argument("--steps", type=_positive("--steps"), default=2000)
    p.add_argument("--starts", type=int, default=0, help="start poses (0: all of the world's)")
    p.add_argument(
        "--held-out",
        type=_count("--held-out"),
        default=0,
        help="more random start poses beside the walls, drawn from --seed + 104729 (training draws from --seed)",
    )
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("demo", help="the whole pipeline on small defaults, ending in an HTML report")
    common(p, "runs/demo")
    p.add_argument("--preset", default="default", help="quick (about 2 min), default (about 10 min) or paper")
    p.add_argument("--quick", dest="preset", action="store_const", const="quick", help="same as --preset quick")
    p.add_argument("--paper", dest="preset", action="store_const", const="paper", help="same as --preset paper")
    p.add_argument(
        "--hybrid-from-baseline",
        action="store_true",
        help="seed the hybrid swarms with the lidar baseline's rules (not the paper's method; said in every output)",
    )
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("collect", help="record a camera data set with lidar distances and in-range labels")
    common(p, None)
    p.add_argument("--world", action="append", help="a world to drive in (repeat for several; default train)")
    p.add_argument("--n", type=_positive("--n"), default=20000, help="frames (default 20000)")
    p.add_argument("--robots", type=_positive("--robots"), default=64, help="episodes driven at once (one part)")
    p.add_argument("--episode-steps", type=_positive("--episode-steps"), default=240, help="control steps per episode")
    p.add_argument(
        "--controller",
        action="append",
        metavar="BUNDLE",
        help="a controller bundle (lidar or hybrid) that drives a share of the episodes: data aggregation "
        "along its own trajectories (repeat for several)",
    )
    p.add_argument(
        "--controller-share",
        type=_share("--controller-share"),
        help="share of the episodes the controllers drive (default 0.5 with --controller)",
    )
    p.add_argument(
        "--appearance",
        type=_share("--appearance"),
        default=0.0,
        help="share of the episodes drawn in a random look (floor, walls, sky, light: sim2d.appearance); "
        "default 0, the world file's own colours",
    )
    p.add_argument(
        "--masks",
        action="store_true",
        help="also write masks.safetensors: per frame and sector the pixels that show the wall the lidar measured "
        "(ground truth for saliency maps; about 6 kB a frame)",
    )
    p.add_argument("--resume", action="store_true", help="reuse the parts a killed collection left")
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("train-cnn", help="train the distance CNN (multi-task or regression)")
    common(p, None)
    p.add_argument(
        "--dataset",
        required=True,
        action="append",
        help="a data set folder from xfuzzy collect (repeat to train on several, e.g. aggregated data)",
    )
    p.add_argument("--init", metavar="CNN_BUNDLE", help="start from this CNN's weights (fine-tuning)")
    p.add_argument("--kind", choices=["multitask", "regression"], default="multitask")
    p.add_argument("--epochs", type=_positive("--epochs"), default=20)
    p.add_argument("--batch-size", type=_positive("--batch-size"), default=64)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in OUT")
    p.set_defaults(func=cmd_train_cnn)

    p = sub.add_parser("explain", help="the HTML explanation report of a saved controller or a run folder")
    common(p, "")  # --out optional: the report goes next to the model (BUNDLE/report, RUN/report)
    p.add_argument("target", help="a controller bundle, a training folder with bundle/, or a run folder")
    p.add_argument("--world", default=None, help="world to explain in (default: the training world)")
    p.add_argument("--images", type=_positive("--images"), default=5, help="frames in the saliency grids")
    p.add_argument("--stride", type=_positive("--stride"), default=4, help="occlusion stride in pixels (1..4)")
    p.add_argument("--timeline-steps", type=_positive("--timeline-steps"), default=50)
    p.set_defaults(func=cmd_explain)

    p = sub.add_parser(
        "export",
        help="write a controller's rules as FuzzyLite .fll, MATLAB .fis and a table",
        description="Write the rules of a tsk bundle, or of the FNN part (fnn/) of a hybrid bundle (its CNN has "
        "no rules; use the bundle's cnn/ folder as is), as FuzzyLite .fll, MATLAB .fis and a Markdown table.",
    )
    common(p, None)
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.set_defaults(func=cmd_export)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse already printed the reason
        return int(e.code) if isinstance(e.code, int) else 2
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except (UsageError, WorldError, BundleError, DatasetError, FileNotFoundError) as e:
        print(f"xfuzzy {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"xfuzzy {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
