"""The ``xfuzzy`` commands: one function per verb, each taking the parsed arguments (``xfuzzy.cli``
builds the parser and reports errors)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from reports.tables import interpretability_line
from xfuzzy.cli_support import (
    UsageError,
    bars,
    dask_client,
    driver,
    guard_out,
    input_source,
    load_cnn,
    load_init,
    loaded_controller,
    prepare_out,
    world_arg,
)
from xfuzzy.explain.load import bundle_folder, bundle_kind, controller_tsk, refuse_pickle


def _train_config(args: argparse.Namespace, camera: Any) -> Any:
    """The ``FNNTrainConfig`` of ``xfuzzy train-fnn``'s flags (``camera``: the one its images come from)."""
    from sim2d import SimConfig
    from xfuzzy.control.objectives import InterpretabilityPressure
    from xfuzzy.control.rollout import RolloutConfig
    from xfuzzy.control.train import FNNTrainConfig
    from xfuzzy.optim.movbpso import PSOConfig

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


def cmd_train_fnn(args: argparse.Namespace) -> int:
    from xfuzzy.control.train import train_fnn

    worlds = [world_arg(w) for w in (args.world or ["train"])]
    if len(worlds) > 1 and (args.scheduler or args.workers):
        raise UsageError("--world: training on a Dask cluster takes one world; give --world once")
    source, package, camera = input_source(args)
    initial = load_init(args.init) if args.init else None
    out = prepare_out(args.out, args.force)
    cfg = _train_config(args, camera)
    problem = None
    client = dask_client(args)
    if client is not None:
        from xfuzzy.control.distributed import DistributedProblem, SourceSpec

        spec = SourceSpec("lidar") if args.inputs == "lidar" else SourceSpec("cnn", str(bundle_folder(args.cnn)))
        problem = DistributedProblem(worlds[0], client, spec, cfg.rollout, input_range=cfg.input_range)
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
        problem=problem,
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
    from xfuzzy.control.selection import unverified_warning

    warning = unverified_warning(summary, f"{source.name} FNN")
    if warning:
        print(warning)
    from reports.training import training_figures
    from xfuzzy.control.train import OBJECTIVE_NAMES
    from xfuzzy.modelcard import write_model_card

    training_figures(out, OBJECTIVE_NAMES)
    print(f"wrote {out / 'bundle'} and {out / 'training.json'}; model card {write_model_card(out / 'bundle')}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate, write_evaluation
    from xfuzzy.control.rollout import RolloutConfig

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
    print(interpretability_line(summary["interpretability"]))
    print(f"wrote {out / 'metrics.json'}, {out / 'trajectory.json'}, {out / 'trajectory.png'}")
    from xfuzzy.modelcard import refresh_quietly

    cards, problem = refresh_quietly(args.bundle, evaluation=out)  # the bundle's README.md gains this evaluation
    print(f"updated the model card {cards[0]}" if cards else f"model card not updated: {problem}")
    return 0


def cmd_collect(args: argparse.Namespace) -> int:
    from sim2d import CameraConfig
    from xfuzzy.vision.dataset import collect_dataset
    from xfuzzy.vision.driving import CollectSettings

    worlds = [world_arg(w) for w in (args.world or ["train"])]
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
            camera=CameraConfig(
                width=args.camera_size,
                height=args.camera_size,
                supersample=args.camera_supersample,
                vertical_zoom=args.camera_vertical_zoom,
                fov_deg=args.camera_fov_deg,
                yaw_deg=args.camera_yaw_deg,
            ),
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


def cmd_train_cnn(args: argparse.Namespace) -> int:
    import tempfile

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
                color_augment=args.color_augment,
                precision=args.precision,
                resume=args.resume,
                progress=bars(args),
                init=init,
            )
        except ValueError as e:
            raise UsageError(str(e)) from None
    from xfuzzy.modelcard import write_model_card

    print(describe(res.metrics))
    print(f"wrote {out}; model card {write_model_card(out)}")
    return 0


def cmd_explain(args: argparse.Namespace) -> int:
    from xfuzzy.explain.attribution import parse_methods
    from xfuzzy.explain.run import explain
    from xfuzzy.runlayout import RunLayout
    from xfuzzy.vision.inference import configure_allocator

    try:
        methods = parse_methods(args.methods)
    except ValueError as e:
        raise UsageError(f"--{e}") from None
    configure_allocator()
    target = Path(args.target)
    refuse_pickle(target)
    if not target.exists():
        raise UsageError(f"{target}: no such bundle or run folder")
    # default: next to the model: RUN/report for a run folder, BUNDLE/report for a bundle (travels with it)
    run = RunLayout(target).is_run()
    out = Path(args.out) if args.out else (target if run else bundle_folder(target)) / "report"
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
            methods=methods,
            truth_frames=args.truth_frames,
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

    # each of these flags' dest is the preset field it replaces; left out, the preset's value stays
    fields = (
        "camera_size",
        "camera_supersample",
        "camera_vertical_zoom",
        "camera_fov_deg",
        "camera_yaw_deg",
        "images",
        "aggregate_images",
        "cnn_precision",
    )
    overrides: dict[str, Any] = {f: getattr(args, f) for f in fields if getattr(args, f) is not None}
    if args.hybrid_init:
        overrides["hybrid_from_baseline"] = args.hybrid_init == "baseline"
    try:
        preset = preset_by_name(args.preset, **overrides)
    except ValueError as e:
        raise UsageError(str(e)) from None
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
    from xfuzzy.bundle import write_json_atomic
    from xfuzzy.pipeline import run_demo
    from xfuzzy.seeds import parse_seeds, seeds_summary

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


def cmd_sweep(args: argparse.Namespace) -> int:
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


def cmd_export(args: argparse.Namespace) -> int:
    from xfuzzy.fuzzy.export import to_fis, to_fll
    from xfuzzy.fuzzy.labels import rule_table

    folder, kind = bundle_kind(args.bundle, ("tsk", "hybrid"), "has no fuzzy rules to export")
    tsk = controller_tsk(folder, kind)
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


def cmd_explore(args: argparse.Namespace) -> int:
    from xfuzzy.explore import serve

    try:
        return serve(args.bundle, args.world, args.port)
    except OSError as e:  # the port is taken or not ours to use
        raise UsageError(f"--port {args.port}: cannot listen on 127.0.0.1:{args.port} ({e.strerror or e})") from None


def cmd_simplify(args: argparse.Namespace) -> int:
    from xfuzzy.bundle import load_bundle, read_model_json
    from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, evaluate
    from xfuzzy.control.rollout import RolloutConfig
    from xfuzzy.control.simplify import check_simplified, save_simplified, trained_worlds
    from xfuzzy.fuzzy.interpretability import distinguishability
    from xfuzzy.modelcard import write_model_card
    from xfuzzy.presets import UNSEEN

    folder, kind = bundle_kind(args.bundle, ("tsk", "hybrid"), "has no fuzzy rules to simplify")
    loaded = loaded_controller(folder)
    tsk, source, label = loaded.controller, loaded.source, loaded.label
    meta_json = read_model_json(folder / "fnn" if kind == "hybrid" else folder)
    found = meta_json.get("metadata")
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
    original = load_bundle(folder, kind=kind)
    out = save_simplified(check, original, args.out, metadata, str(folder))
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
    verdict = "drives as well" if check.drives_as_well else "does NOT drive as well (it loses starts)"
    print(f"the simplified controller {verdict}; wrote {out}; model card {write_model_card(out)}")
    return 0
