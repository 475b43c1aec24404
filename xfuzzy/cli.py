"""The ``xfuzzy`` command line.

Every command takes ``--seed`` and ``--out``, shows progress bars on long work (not when the output
is not a terminal, or with ``--quiet``), exits 0 on success and 2 on bad usage or input with a
one-line reason (no traceback for user errors). The same seed on the same machine gives the same
results.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from sim2d import CameraConfig, WorldError
from xfuzzy.bundle import BundleError
from xfuzzy.cli_support import (
    UsageError,
    camera_fov,
    camera_size,
    camera_yaw,
    config_default,
    count,
    number_between,
    positive,
    share,
    supersample,
    vertical_zoom,
)
from xfuzzy.cli_world import world_parser
from xfuzzy.commands import (
    cmd_collect,
    cmd_demo,
    cmd_evaluate,
    cmd_explain,
    cmd_explore,
    cmd_export,
    cmd_simplify,
    cmd_sweep,
    cmd_train_cnn,
    cmd_train_fnn,
    interpretability_line,
)
from xfuzzy.control.evaluate import EvalConfig
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.control.train import INPUT_MODES, FNNTrainConfig
from xfuzzy.optim.config import PSOConfig
from xfuzzy.vision.config import KINDS, PRECISIONS, CNNTrainConfig
from xfuzzy.vision.dataset import DatasetError
from xfuzzy.vision.driving import CollectSettings

__all__ = ["UsageError", "build_parser", "interpretability_line", "main"]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="xfuzzy", description="Explainable hybrid CNN + fuzzy wall-following robot.")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    _train_fnn_parser(sub)
    _sweep_parser(sub)
    _evaluate_parser(sub)
    _demo_parser(sub)
    _collect_parser(sub)
    _train_cnn_parser(sub)
    _explain_parser(sub)
    _export_parser(sub)
    _simplify_parser(sub)
    _explore_parser(sub)
    world_parser(sub)
    return ap


def _cluster(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", help="run on a Dask cluster: the scheduler's address (tcp://host:8786)")
    g.add_argument("--workers", type=positive("--workers"), help="run on a local Dask cluster of N processes")


def _common(p: argparse.ArgumentParser, out: str | None) -> None:
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default=out, required=out is None, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder xfuzzy did not create")


def _train_fnn_parser(sub: Any) -> None:
    p = sub.add_parser("train-fnn", help="train the fuzzy controller with MO-VBPSO")
    _common(p, None)
    p.add_argument("--inputs", choices=["lidar", "cnn"], default="lidar", help="where S1..S4 come from")
    p.add_argument(
        "--world",
        action="append",
        help="world name or file to train in (repeat for several: the objectives average over all; default train)",
    )
    p.add_argument(
        "--particles", type=positive("--particles"), **config_default(PSOConfig, "n_particles", "swarm size")
    )
    p.add_argument(
        "--generations", type=positive("--generations"), **config_default(PSOConfig, "n_generations", "generations")
    )
    p.add_argument(
        "--steps", type=positive("--steps"), **config_default(RolloutConfig, "max_steps", "steps per training episode")
    )
    p.add_argument(
        "--starts", type=positive("--starts"), **config_default(RolloutConfig, "n_starts", "start poses per particle")
    )
    p.add_argument(
        "--verify-steps",
        type=positive("--verify-steps"),
        **config_default(FNNTrainConfig, "verify_steps", "steps per episode of the verification of candidates"),
    )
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
    p.add_argument(
        "--no-pressure",
        action="store_true",
        help="train on the paper's unscaled objectives (no interpretability pressure)",
    )
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    _cluster(p)
    p.set_defaults(func=cmd_train_fnn)


def _sweep_parser(sub: Any) -> None:
    p = sub.add_parser("sweep", help="train and evaluate over seeds x worlds x input kinds; a results table")
    _common(p, None)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--worlds", nargs="+", default=["train"])
    p.add_argument("--inputs", nargs="+", choices=["lidar", "cnn"], default=["lidar"])
    p.add_argument("--cnn", help="CNN bundle for the cnn inputs")
    p.add_argument("--particles", type=positive("--particles"), default=20)
    p.add_argument("--generations", type=positive("--generations"), default=10)
    p.add_argument("--steps", type=positive("--steps"), default=1000)
    p.add_argument("--starts", type=positive("--starts"), default=1)
    p.add_argument(
        "--eval-steps",
        type=positive("--eval-steps"),
        **config_default(EvalConfig, "max_steps", "steps per evaluation episode"),
    )
    _cluster(p)
    p.set_defaults(func=cmd_sweep)


def _evaluate_parser(sub: Any) -> None:
    p = sub.add_parser("evaluate", help="drive a saved controller in a world and measure it")
    _common(p, None)
    p.add_argument("bundle", help="controller bundle (or a training folder with bundle/)")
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
            "more random start poses beside the walls, drawn from --seed + 104729 (training draws from --seed)",
        ),
    )
    p.add_argument(
        "--precision",
        choices=("fp32", "bf16"),
        default=None,
        help="run a hybrid's CNN in this arithmetic instead of its bundle's own (model.json inference.precision)",
    )
    p.set_defaults(func=cmd_evaluate)


def _demo_parser(sub: Any) -> None:
    p = sub.add_parser("demo", help="the whole pipeline on small defaults, ending in an HTML report")
    _common(p, "runs/demo")
    p.add_argument(
        "--preset",
        default="default",
        help="quick (about 2 min), default (about 10 min), full (the hybrid's budget equal to the baseline's, "
        "about 25 min) or paper",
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
        "--camera-size",
        type=camera_size("--camera-size"),
        help="side of the square camera frame in pixels, a multiple of 16 (default: the preset's, 64); "
        "96 costs the CNNs 2.25x the arithmetic",
    )
    p.add_argument(
        "--camera-supersample",
        type=supersample("--camera-supersample"),
        help="render each pixel from N x N rays and average them (anti-aliased wall edges; default: the preset's)",
    )
    p.add_argument(
        "--camera-vertical-zoom",
        type=vertical_zoom("--camera-vertical-zoom"),
        help="the rows' focal length over the columns', 1 to 4: rows that resolve depth Z times finer at the "
        "horizon, over 1/Z of the vertical view (default: the preset's)",
    )
    p.add_argument(
        "--camera-fov",
        dest="camera_fov_deg",
        metavar="DEG",
        type=camera_fov("--camera-fov"),
        help="horizontal field of view in degrees (default: the preset's, 90, which ends exactly at S4's edge "
        "straight ahead; 100 leaves the frame 5 degrees past it on each side)",
    )
    p.add_argument(
        "--camera-yaw",
        dest="camera_yaw_deg",
        metavar="DEG",
        type=camera_yaw("--camera-yaw"),
        help="aim of the camera in degrees left of the heading (default: the preset's, 45); the frame must "
        "see 0 to 90 degrees left, where S1..S4 lie",
    )
    p.add_argument(
        "--cnn-precision",
        choices=PRECISIONS,
        help="the CNNs' training arithmetic: auto (bf16 autocast where the CPU has native bf16, else fp32), "
        "fp32 or bf16 (default: the preset's, auto)",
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


def _collect_parser(sub: Any) -> None:
    p = sub.add_parser("collect", help="record a camera data set with lidar distances and in-range labels")
    _common(p, None)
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
    p.add_argument(
        "--camera-size",
        type=camera_size("--camera-size"),
        default=CameraConfig().width,
        help=f"side of the square camera frame in pixels, a multiple of 16 (default {CameraConfig().width})",
    )
    p.add_argument(
        "--camera-supersample",
        type=supersample("--camera-supersample"),
        default=CameraConfig().supersample,
        help=f"render each pixel from N x N rays and average them, 1 to 4 (default {CameraConfig().supersample}: none)",
    )
    p.add_argument(
        "--camera-vertical-zoom",
        type=vertical_zoom("--camera-vertical-zoom"),
        default=CameraConfig().vertical_zoom,
        help="the rows' focal length over the columns', 1 to 4 "
        f"(default {CameraConfig().vertical_zoom:g}: square pixels)",
    )
    p.add_argument(
        "--camera-fov",
        dest="camera_fov_deg",
        metavar="DEG",
        type=camera_fov("--camera-fov"),
        default=CameraConfig().fov_deg,
        help=f"horizontal field of view in degrees (default {CameraConfig().fov_deg:g})",
    )
    p.add_argument(
        "--camera-yaw",
        dest="camera_yaw_deg",
        metavar="DEG",
        type=camera_yaw("--camera-yaw"),
        default=CameraConfig().yaw_deg,
        help=f"aim of the camera in degrees left of the heading (default {CameraConfig().yaw_deg:g})",
    )
    p.add_argument("--resume", action="store_true", help="reuse the parts a killed collection left")
    p.set_defaults(func=cmd_collect)


def _train_cnn_parser(sub: Any) -> None:
    p = sub.add_parser("train-cnn", help="train the distance CNN (multi-task or regression)")
    _common(p, None)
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


def _explain_parser(sub: Any) -> None:
    p = sub.add_parser("explain", help="the HTML explanation report of a saved controller or a run folder")
    _common(p, "")  # --out optional: the report goes next to the model (BUNDLE/report, RUN/report)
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


def _export_parser(sub: Any) -> None:
    p = sub.add_parser(
        "export",
        help="write a controller's rules as FuzzyLite .fll, MATLAB .fis and a table",
        description="Write the rules of a tsk bundle, or of the FNN part (fnn/) of a hybrid bundle (its CNN has "
        "no rules; use the bundle's cnn/ folder as is), as FuzzyLite .fll, MATLAB .fis and a Markdown table.",
    )
    _common(p, None)
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.set_defaults(func=cmd_export)


def _simplify_parser(sub: Any) -> None:
    from xfuzzy.fuzzy.simplify import MERGE_JACCARD

    p = sub.add_parser(
        "simplify",
        help="drop the rules that decide nothing, merge near-identical terms, refit; checked in the closed loop",
        description="Simplify a controller's rules on its own evaluation steps in its training worlds, drive the "
        "full and the simplified one from the same starts in every world, and write the simplified one as a "
        "bundle of the same kind whose model card says what was removed and how both drove.",
    )
    _common(p, None)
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
        help="random start poses per world beside the file's, drawn from --seed + 104729 (default 4)",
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


def _explore_parser(sub: Any) -> None:
    from xfuzzy.explore.server import port_number

    p = sub.add_parser(
        "explore",
        help="a live web app on 127.0.0.1: move the robot, watch the camera, the CNN, the rules and the steering",
    )
    p.add_argument("bundle", help="a tsk or hybrid bundle (or a training folder with bundle/)")
    p.add_argument("--world", default=None, help="world name or file (default: the world the bundle was trained in)")
    p.add_argument("--port", type=port_number, default=8765, help="port on 127.0.0.1 (default 8765; 0: any free port)")
    p.set_defaults(func=cmd_explore)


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
