"""``xfuzzy explain``, ``xfuzzy export`` and ``xfuzzy explore``: a saved controller explained in a
report, its rules written out, and explored live; each verb's parser beside its handler."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from xfuzzy.cli.common import UsageError, add_precision_flag, add_run_flags, count, positive, prepare_out
from xfuzzy.explain.load import bundle_folder, bundle_kind, controller_tsk, refuse_pickle

# --- xfuzzy explain -------------------------------------------------------------------------------


def add_explain(sub: Any) -> None:
    """Add ``xfuzzy explain`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser("explain", help="the HTML explanation report of a saved controller or a run folder")
    add_run_flags(p, "")  # --out optional: the report goes next to the model (BUNDLE/report, RUN/report)
    p.add_argument("target", help="a controller bundle, a training folder with bundle/, or a run folder")
    p.add_argument("--world", default=None, help="world to explain in (default: the training world)")
    p.add_argument("--images", type=positive("--images"), default=5, help="frames in the saliency grids")
    p.add_argument("--stride", type=positive("--stride"), default=4, help="occlusion stride in pixels (1..4)")
    p.add_argument("--timeline-steps", type=positive("--timeline-steps"), default=50)
    p.add_argument(
        "--methods",
        default="occlusion,smoothgrad",
        help="saliency methods, comma-separated: occlusion, smoothgrad, saliency, ig, gradientshap, gradcam or "
        "'all' (default: the paper's occlusion,smoothgrad)",
    )
    p.add_argument(
        "--truth-frames",
        type=count("--truth-frames"),
        default=20,
        help="frames of the check of the maps against the renderer's ground truth (0: leave it out; default 20)",
    )
    p.set_defaults(func=cmd_explain)


def _report_folder(target: Path, out: str, force: bool) -> Path:
    """Where the report goes: ``--out``, else next to the model (RUN/report for a run folder, BUNDLE/report
    for a bundle, so that it travels with it); a foreign non-empty folder is refused without ``force``."""
    from xfuzzy.pipeline import RunLayout

    folder = Path(out) if out else (target if RunLayout(target).is_run() else bundle_folder(target)) / "report"
    if folder.exists() and any(folder.iterdir()) and not (folder / "index.html").exists() and not force:
        raise UsageError(f"--out {folder}: a non-empty folder that is not a report; pass --force to replace it")
    return folder


def cmd_explain(args: argparse.Namespace) -> int:
    """Write the explanation report of the bundle or run folder ``xfuzzy explain`` names.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    from xfuzzy.explain.attribution import parse_methods
    from xfuzzy.explain.run import explain
    from xfuzzy.modelcard import refresh_quietly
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
    out = _report_folder(target, args.out, args.force)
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
    cards, problem = refresh_quietly(target, report=index)  # every card the target names links the report
    print(f"wrote {index}")
    print(f"open in a browser: {Path(index).resolve()}")
    print("updated the model card " + ", ".join(map(str, cards)) if cards else f"model card not updated: {problem}")
    return 0


# --- xfuzzy export --------------------------------------------------------------------------------


def add_export(sub: Any) -> None:
    """Add ``xfuzzy export`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`)."""
    p = sub.add_parser(
        "export",
        help="write a controller's rules as FuzzyLite .fll, MATLAB .fis and a table",
        description="Write the rules of a tsk bundle, or of the FNN part (fnn/) of a hybrid bundle (its CNN has "
        "no rules; use the bundle's cnn/ folder as is), as FuzzyLite .fll, MATLAB .fis and a Markdown table.",
    )
    add_run_flags(p, None)
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.set_defaults(func=cmd_export)


def cmd_export(args: argparse.Namespace) -> int:
    """Write the rules of the bundle ``xfuzzy export`` names as .fll, .fis and a Markdown table.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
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


# --- xfuzzy explore -------------------------------------------------------------------------------


def add_explore(sub: Any) -> None:
    """Add ``xfuzzy explore`` (``sub``: the subparsers of :func:`xfuzzy.cli.build_parser`).

    Of the common flags it takes ``--precision`` (evaluate's: the CNN's arithmetic); it writes no folder
    and draws nothing at random, so ``--out``, ``--force`` and ``--seed`` would do nothing, and it shows no
    progress bar for ``--quiet`` to hide.
    """
    from xfuzzy.explore.server import port_number

    p = sub.add_parser(
        "explore",
        help="a live web app on 127.0.0.1: move the robot, watch the camera, the CNN, the rules and the steering",
    )
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.add_argument("--world", default=None, help="world name or file (default: the world the bundle was trained in)")
    p.add_argument("--port", type=port_number, default=8765, help="port on 127.0.0.1 (default 8765; 0: any free port)")
    add_precision_flag(p)
    p.set_defaults(func=cmd_explore)


def cmd_explore(args: argparse.Namespace) -> int:
    """Serve the explorer of the bundle ``xfuzzy explore`` names until Ctrl-C or SIGTERM.

    Args:
        args: the parsed command line.

    Returns:
        The exit code, 0.
    """
    from xfuzzy.explore import serve

    try:
        return serve(args.bundle, args.world, args.port, precision=args.precision)
    except OSError as e:  # the port is taken or not ours to use
        raise UsageError(f"--port {args.port}: cannot listen on 127.0.0.1:{args.port} ({e.strerror or e})") from None
