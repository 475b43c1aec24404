"""``xfuzzy collect``, ``xfuzzy train-cnn`` and ``xfuzzy train-fnn``: the data set, the CNN and the
fuzzy controller, each verb's parser beside its handler."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from xfuzzy.cli.common import (
    UsageError,
    add_camera_flags,
    add_cluster_flags,
    add_run_flags,
    bars,
    camera_from_args,
    config_default,
    count,
    dask_client,
    guard_out,
    load_cnn,
    loaded_controller,
    positive,
    prepare_out,
    share,
    world_arg,
)
from xfuzzy.cli.teach import add_teach_flags, teach
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.control.train import INPUT_MODES, FNNTrainConfig
from xfuzzy.explain.load import bundle_folder, bundle_kind, controller_tsk, refuse_pickle
from xfuzzy.optim import PSOConfig
from xfuzzy.vision.config import KINDS, PRECISIONS, CNNTrainConfig
from xfuzzy.vision.driving import CollectSettings

# --- xfuzzy collect -------------------------------------------------------------------------------


def add_collect(sub: Any) -> None:
    """Add ``xfuzzy collect`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser("collect", help="record a camera data set with lidar distances and in-range labels")
    add_run_flags(p, None)
    p.add_argument("--world", action="append", help="a world to drive in (repeat for several; default train)")
    p.add_argument("--n", type=positive("--n"), default=20000, help="frames (default 20000)")
    p.add_argument(
        "--robots",
        type=positive("--robots"),
        **config_default(CollectSettings, "robots", "episodes driven at once (one part)"),
    )
    p.add_argument(
        "--episode-steps",
        type=positive("--episode-steps"),
        **config_default(CollectSettings, "episode_steps", "control steps per episode"),
    )
    p.add_argument(
        "--controller",
        action="append",
        metavar="BUNDLE",
        help="a controller bundle (lidar or hybrid) that drives a share of the episodes: data aggregation "
        "along its own trajectories (repeat for several)",
    )
    p.add_argument(
        "--controller-share",
        type=share("--controller-share"),
        help="share of the episodes the controllers drive (default 0.5 with --controller)",
    )
    p.add_argument(
        "--appearance",
        type=share("--appearance"),
        **config_default(
            CollectSettings,
            "appearance",
            "share of the episodes drawn in a random look (floor, walls, sky, light: sim2d.appearance); "
            "0: the world file's own colours",
        ),
    )
    p.add_argument(
        "--masks",
        action="store_true",
        help="also write masks.safetensors: per frame and sector the pixels that show the wall the lidar measured "
        "(ground truth for saliency maps; about 6 kB a frame)",
    )
    add_camera_flags(p, preset=False)
    p.add_argument("--resume", action="store_true", help="reuse the parts a killed collection left")
    p.set_defaults(func=cmd_collect)


def driver(path: str) -> Any:
    """A controller bundle as a driver of data collection (``xfuzzy collect --controller``).

    Args:
        path: the bundle ``--controller`` names.

    Returns:
        A :class:`xfuzzy.vision.driving.ControllerDriver` whose identity is the hash of the bundle's files.
    """
    import hashlib

    from xfuzzy.vision.driving import ControllerDriver

    loaded = loaded_controller(path)
    h = hashlib.sha256()
    folder = loaded.folder
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(folder)).encode())
        h.update(f.read_bytes())
    label = f"{loaded.label} ({folder})"
    return ControllerDriver(loaded.controller, loaded.source, label, identity=h.hexdigest(), camera=loaded.camera)


def cmd_collect(args: argparse.Namespace) -> int:
    """Record the data set ``xfuzzy collect`` asks for; 0 on success.

    Args:
        args: the parsed command line.

    Returns:
        The exit code.
    """
    from xfuzzy.vision.dataset import collect_dataset

    worlds = [world_arg(w) for w in (args.world or ["train"])]
    camera = camera_from_args(args)
    out = Path(args.out)
    guard_out(out, args.force, ours=lambda p: (p / "manifest.json").exists() or (p / "parts").exists())
    drivers = [driver(path) for path in args.controller or []]
    share = args.controller_share if args.controller_share is not None else (0.5 if drivers else 0.0)
    try:
        settings = CollectSettings(
            robots=args.robots, episode_steps=args.episode_steps, appearance=args.appearance
        ).with_controller_share(share)
        manifest = collect_dataset(
            worlds,
            args.n,
            out,
            seed=args.seed,
            settings=settings,
            camera=camera,
            drivers=drivers,
            resume=args.resume,
            overwrite=not args.resume,
            progress=bars(args),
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


# --- xfuzzy train-cnn -----------------------------------------------------------------------------


def add_train_cnn(sub: Any) -> None:
    """Add ``xfuzzy train-cnn`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser("train-cnn", help="train the distance CNN (multi-task or regression)")
    add_run_flags(p, None)
    p.add_argument(
        "--dataset",
        required=True,
        action="append",
        help="a data set folder from xfuzzy collect (repeat to train on several, e.g. aggregated data)",
    )
    p.add_argument("--init", metavar="CNN_BUNDLE", help="start from this CNN's weights (fine-tuning)")
    p.add_argument("--kind", choices=KINDS, **config_default(CNNTrainConfig, "kind", "the CNN's heads"))
    p.add_argument("--epochs", type=positive("--epochs"), **config_default(CNNTrainConfig, "epochs", "most epochs"))
    p.add_argument(
        "--batch-size", type=positive("--batch-size"), **config_default(CNNTrainConfig, "batch_size", "frames per step")
    )
    p.add_argument("--lr", type=float, **config_default(CNNTrainConfig, "lr", "Adam learning rate"))
    p.add_argument(
        "--color-augment",
        action="store_true",
        help="photometric colour augmentation of every batch (channel order, gains, saturation, brightness: "
        "xfuzzy.vision.augment)",
    )
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        **config_default(
            CNNTrainConfig,
            "precision",
            "training arithmetic: auto is bf16 autocast where the CPU has native bf16, else fp32",
        ),
    )
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in OUT")
    p.set_defaults(func=cmd_train_cnn)


def cmd_train_cnn(args: argparse.Namespace) -> int:
    """Train the CNN ``xfuzzy train-cnn`` asks for on one or several data sets; 0 on success.

    Args:
        args: the parsed command line.

    Returns:
        The exit code.
    """
    import tempfile

    from xfuzzy.modelcard import write_model_card
    from xfuzzy.vision.aggregate import merge_datasets
    from xfuzzy.vision.inference import configure_allocator
    from xfuzzy.vision.train import describe, train_cnn

    configure_allocator()
    for d in args.dataset:
        refuse_pickle(d)
        if not (Path(d) / "manifest.json").exists():
            raise UsageError(f"--dataset {d}: no manifest.json (make one with xfuzzy collect)")
    out = Path(args.out)
    guard_out(out, args.force, ours=lambda p: (p / "model.json").exists() or (p / "checkpoint").exists())
    init = load_cnn(args.init, "--init") if args.init else None
    with tempfile.TemporaryDirectory(prefix="xfuzzy-merged-") as tmp:
        dataset = args.dataset[0]
        try:
            if len(args.dataset) > 1:  # aggregated data: one data set of all (each frame keeps its split)
                dataset = str(Path(tmp) / "merged")
                merge_datasets(args.dataset, dataset)
            res = train_cnn(
                dataset,
                args.kind,
                out,
                seed=args.seed,
                epochs=args.epochs,
                batch_size=args.batch_size,
                lr=args.lr,
                color_augment=args.color_augment,
                precision=args.precision,
                resume=args.resume,
                progress=bars(args),
                init=init,
            )
        except ValueError as e:
            raise UsageError(str(e)) from None
    print(describe(res.metrics))
    print(f"wrote {out}; model card {write_model_card(out)}")
    return 0


# --- xfuzzy train-fnn -----------------------------------------------------------------------------


def add_train_fnn(sub: Any) -> None:
    """Add ``xfuzzy train-fnn`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser("train-fnn", help="train the fuzzy controller with MO-VBPSO")
    add_run_flags(p, None)
    p.add_argument("--inputs", choices=["lidar", "cnn"], default="lidar", help="where S1..S4 come from")
    p.add_argument(
        "--world",
        action="append",
        help="world name or file to train in (repeat for several: the objectives average over all; default train)",
    )
    _budget_flags(p)
    p.add_argument("--cnn", help="CNN bundle for --inputs cnn")
    p.add_argument(
        "--init",
        help="a pretrained controller bundle whose rules seed one particle (default: from scratch); "
        "the bundle's model.json records it as metadata.initialised_from",
    )
    p.add_argument(
        "--input-mode",
        choices=INPUT_MODES,
        **config_default(
            FNNTrainConfig,
            "input_mode",
            "saturate: inputs clamped to the lidar range, so out of range reads 3 m; "
            "sentinel: the paper's unclamped form (out of range reads 10)",
        ),
    )
    p.add_argument(
        "--no-pressure",
        action="store_true",
        help="train on the paper's unscaled objectives (no interpretability pressure)",
    )
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    add_cluster_flags(p)
    add_teach_flags(p)
    p.set_defaults(func=cmd_train_fnn)


def _budget_flags(p: argparse.ArgumentParser) -> None:
    """train-fnn's swarm, episodes, starts and verification: each flag a config field, with its default."""
    for flag, config, field, what in (
        ("particles", PSOConfig, "n_particles", "swarm size"),
        ("generations", PSOConfig, "n_generations", "generations"),
        ("steps", RolloutConfig, "max_steps", "steps per training episode"),
        ("starts", RolloutConfig, "n_starts", "start poses per particle"),
        ("verify-steps", FNNTrainConfig, "verify_steps", "steps per episode of the verification of candidates"),
    ):
        p.add_argument(f"--{flag}", type=positive(f"--{flag}"), **config_default(config, field, what))
    p.add_argument(
        "--random-starts",
        type=count("--random-starts"),
        **config_default(
            RolloutConfig, "random_starts", "more start poses per particle, drawn beside the walls from --seed"
        ),
    )
    for flag, kind, what in (
        ("validation-starts", count, "start poses per world that only the verification of candidates uses"),
        ("max-generations", positive, "train on past --generations until a candidate passes the verification"),
        ("extend-by", positive, "generations per extension of --max-generations"),
    ):
        p.add_argument(
            f"--{flag}", type=kind(f"--{flag}"), **config_default(FNNTrainConfig, flag.replace("-", "_"), what)
        )


def load_init(path: str | Path) -> Any:
    """The TSK of a controller bundle (lidar or hybrid) that ``--init`` names, to start training from."""
    tsk = controller_tsk(*bundle_kind(path, ("tsk", "hybrid"), "is not a controller to start from", "--init"))
    if tsk.first_order:
        raise UsageError(
            f"--init {path}: its rules are first order; the swarm searches the paper's constant consequents "
            "(a first-order search is not built yet)"
        )
    return tsk


def input_source(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """What ``--inputs`` and ``--cnn`` ask for.

    Args:
        args: the parsed command line of ``xfuzzy train-fnn``.

    Returns:
        (input source, packaging of the trained TSK or None, camera the images come from).
    """
    from sim2d import CameraConfig
    from xfuzzy.control.hybrid import HybridController
    from xfuzzy.control.rollout import LidarInput
    from xfuzzy.control.selection import SELECTION_RULE
    from xfuzzy.vision.inference import estimator_for

    if args.inputs == "lidar":
        if args.cnn:
            raise UsageError("--cnn is only used with --inputs cnn")
        return LidarInput(), None, CameraConfig()
    if not args.cnn:
        raise UsageError("--inputs cnn needs --cnn CNN_BUNDLE (from xfuzzy train-cnn)")
    cnn = load_cnn(args.cnn)
    camera = cnn.camera or CameraConfig()
    probe = HybridController(cnn=cnn, fnn=None, camera=camera)  # type: ignore[arg-type]
    source = probe.source(estimator_for(cnn))  # the CNN in its bundle's own arithmetic, as every command drives it

    def package(tsk: Any) -> Any:
        return HybridController(cnn=cnn, fnn=tsk, camera=camera, selection=SELECTION_RULE)

    return source, package, camera


def _train_config(args: argparse.Namespace, camera: Any) -> FNNTrainConfig:
    """The ``FNNTrainConfig`` of ``xfuzzy train-fnn``'s flags (``camera``: the one its images come from)."""
    from sim2d import SimConfig
    from xfuzzy.control.objectives import InterpretabilityPressure

    return FNNTrainConfig(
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
        validation_starts=args.validation_starts,
        max_generations=args.max_generations,
        extend_by=args.extend_by,
    )


def _distributed_problem(args: argparse.Namespace, world: Any, cfg: FNNTrainConfig) -> Any:
    """The rollouts on the Dask cluster that ``--scheduler``/``--workers`` name (None: here)."""
    client = dask_client(args)
    if client is None:
        return None
    from xfuzzy.control.distributed import DistributedProblem, SourceSpec

    spec = SourceSpec("lidar") if args.inputs == "lidar" else SourceSpec("cnn", str(bundle_folder(args.cnn)))
    return DistributedProblem(world, client, spec, cfg.rollout, input_range=cfg.input_range)


def cmd_train_fnn(args: argparse.Namespace) -> int:
    """Train the fuzzy controller ``xfuzzy train-fnn`` asks for, then its figures and model card; 0 on success.

    Args:
        args: the parsed command line.

    Returns:
        The exit code.
    """
    from reports.training import training_figures
    from xfuzzy.control.selection import unverified_warning
    from xfuzzy.control.train import OBJECTIVE_NAMES, train_fnn
    from xfuzzy.modelcard import write_model_card

    worlds = [world_arg(w) for w in (args.world or ["train"])]
    if args.teach:
        return teach(args, worlds, input_source(args))
    if any(getattr(args, f) is not None for f in ("rules", "order", "iterations")):
        raise UsageError("--rules, --order and --iterations shape a taught rule base: add --teach")
    if len(worlds) > 1 and (args.scheduler or args.workers):
        raise UsageError("--world: training on a Dask cluster takes one world; give --world once")
    source, package, camera = input_source(args)
    initial = load_init(args.init) if args.init else None
    out = prepare_out(args.out, args.force)
    cfg = _train_config(args, camera)
    summary = train_fnn(
        worlds,
        out,
        config=cfg,
        source=source,
        seed=args.seed,
        resume=args.resume,
        initial=initial,
        progress=bars(args),
        package=package,
        problem=_distributed_problem(args, worlds[0], cfg),
        metadata={"initialised_from": str(args.init)} if args.init else None,
    )
    ok = sum(c["survived_all"] for c in summary["verification"])
    chosen = summary["chosen"]["archive_index"]
    steps = next(c["steps"] for c in summary["verification"] if c["archive_index"] == chosen)
    print(
        f"trained {source.name} FNN in '{'+'.join(w.name for w in worlds)}' in {summary['train_seconds']:.1f} s: "
        f"s-metric {summary['final_s_metric']:.4f}, {ok}/{len(summary['verification'])} verified candidates "
        f"survive every start; chosen survives {min(steps)}..{max(steps)} of {cfg.verify_steps} steps; "
        f"{summary['generations']['used']} generations ({summary['generations']['status']})"
    )
    warning = unverified_warning(summary, f"{source.name} FNN")
    if warning:
        print(warning)
    training_figures(out, OBJECTIVE_NAMES)
    print(f"wrote {out / 'bundle'} and {out / 'training.json'}; model card {write_model_card(out / 'bundle')}")
    return 0
