r"""Model cards (Mitchell et al. 2019, *Model Cards for Model Reporting*) for saved bundles.

:func:`write_model_card` writes ``README.md`` into a bundle folder, generated only from the data the
bundle and the files next to it hold:

- the bundle's ``model.json`` (kind, configuration, rule table, metadata);
- ``training.json`` and ``history.json`` beside the bundle (``xfuzzy train-fnn`` writes them into the
  folder that holds ``bundle/``); for a CNN, its ``metrics.json`` and the data set's ``manifest.json``;
- evaluation summaries (``metrics.json`` of ``xfuzzy evaluate`` or of the demo's
  ``RUN/eval/<controller>/<world>/``, see :func:`xfuzzy.control.evaluate.write_evaluation`), with the
  final pose of each run from ``trajectory.json`` beside them when it is there;
- the explanation report (``xfuzzy explain``): a link to its ``index.html`` and its figures.

The evaluations a card was built from are copied (without the per-step data) into
``evaluations.json`` in the bundle, so a later :func:`refresh` (after another ``xfuzzy evaluate`` or
``xfuzzy explain``) keeps them, re-reading a source file that still exists. Every string that comes
from a user (world names, labels, paths, settings) is escaped for Markdown and HTML by :func:`md`:
a world named ``a|b <script>`` cannot break a table or inject markup.

>>> print(md("unseen|l <script>`x`$ & *y*"))
unseen\|l &lt;script&gt;\`x\`&#36; &amp; \*y\*
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final
from urllib.parse import quote

import numpy as np

import xfuzzy
from xfuzzy.bundle import read_model_json, write_json_atomic, write_text_atomic

CARD: Final = "README.md"
EVALUATIONS: Final = "evaluations.json"
SECTORS: Final = ("S1", "S2", "S3", "S4")
#: A failure within this distance (m) of a wall corner is put down to that corner.
CORNER_RADIUS: Final = 1.5
#: Report figures shown in the card when the report has them (file name in assets/, caption).
REPORT_FIGURES: Final = (
    ("world.png", "the evaluation run in its world"),
    ("membership.png", "membership functions of the rules"),
    ("firing.png", "rule firing along the run"),
    ("occ_reg_multitask.png", "occlusion saliency of the regression head"),
    ("occ_reg_regression.png", "occlusion saliency of the regression CNN"),
    ("sg_multitask.png", "SmoothGrad of the out-of-range probability"),
    ("chain.png", "pixels to steering (chain saliency)"),
)
PAPER: Final = (
    "Explainable Hybrid CNN and FNN Approach Applied on Robotic Wall-Following Behaviour Learning (conference paper)"
)

_BACKSLASH = re.compile(r"([\\`*_{}\[\]()#|])")
_ENTITIES: Final = {"&": "&amp;", "<": "&lt;", ">": "&gt;", "$": "&#36;", "~": "&#126;", '"': "&quot;"}


def md(value: Any) -> str:
    """``value`` as inline Markdown text: one line, HTML-escaped, Markdown punctuation backslash-escaped.

    Backslash escapes are the ones both CommonMark and Python-Markdown read; ``$`` (maths on some
    renderers) and ``~`` (strike-through) become HTML entities.
    """
    text = _BACKSLASH.sub(r"\\\1", " ".join(str(value).split()))
    return "".join(_ENTITIES.get(c, c) for c in text)


def _meta(model: Mapping[str, Any]) -> dict[str, Any]:
    """A model.json's metadata (empty when absent or not an object)."""
    m = model.get("metadata")
    return m if isinstance(m, dict) else {}


def _num(value: Any, fmt: str) -> str:
    """A number in ``fmt``, or "-" for a missing or non-finite value."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return "-"
    if fmt.endswith("d") and not isinstance(value, int):
        return format(int(value), fmt) if float(value).is_integer() else format(value, "g")
    return format(value, fmt)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


# ------------------------------------------------------------------------------------------ sources
def bundle_label(folder: Path, model: Mapping[str, Any] | None = None) -> str:
    """The controller's name as the evaluation tables write it ("lidar FNN", "hybrid FNN (cnn-multitask)")."""
    model = model if model is not None else read_model_json(folder)
    meta = _meta(model)
    kind = model.get("kind")
    if kind == "cnn":
        return f"CNN ({model.get('config', {}).get('kind', 'multitask')})"
    if kind == "hybrid":
        return f"hybrid FNN ({meta.get('inputs', 'cnn')})"
    return "lidar FNN" if meta.get("inputs", "lidar") == "lidar" else f"FNN ({meta.get('inputs')})"


def _run_root(folder: Path) -> Path | None:
    """The demo run folder (config.json + eval/) that holds this bundle, if any."""
    for p in (folder.parent, folder.parent.parent):
        if (p / "config.json").is_file() and (p / "eval").is_dir():
            return p
    return None


def _inputs_of(model: Mapping[str, Any]) -> str:
    meta = _meta(model)
    if model.get("kind") == "cnn":
        return f"cnn-{model.get('config', {}).get('kind', 'multitask')}"
    return str(meta.get("inputs", "lidar"))


def run_evaluations(folder: str | Path) -> list[Path]:
    """The demo's evaluation folders (``RUN/eval/*/*/metrics.json``) of the bundle at ``folder``.

    A controller matches the evaluations of its input source (``metrics.json`` ``inputs``); only a
    bundle directly in a run's stage folder (``RUN/baseline/bundle``, ``RUN/cnn_multitask``) has any, so
    the Fig. 5 controllers in ``RUN/generalisation/`` are not credited with the originals' results.
    A CNN gets the evaluations of the hybrids it feeds (for its on-policy accuracy).
    """
    folder = Path(folder)
    run = _run_root(folder)
    if run is None:
        return []
    inputs = _inputs_of(read_model_json(folder))
    found = []
    for m in sorted((run / "eval").glob("*/*/metrics.json")):
        data = _read_json(m)
        if isinstance(data, dict) and data.get("inputs") == inputs:
            found.append(m.parent)
    return found


def _trim(summary: Mapping[str, Any], source: Path | None) -> dict[str, Any]:
    """An evaluation summary without per-step data; each run gains its final pose from trajectory.json."""
    out = {k: v for k, v in summary.items() if k != "runs"}
    runs = [dict(r) for r in summary.get("runs", [])]
    traj = _read_json(source / "trajectory.json") if source is not None else None
    if isinstance(traj, dict) and len(traj.get("runs", [])) == len(runs):
        for r, t in zip(runs, traj["runs"], strict=True):
            if t.get("poses"):
                r["final_pose"] = t["poses"][-1]
    out["runs"] = runs
    if source is not None:
        out["source"] = str(source / "metrics.json")
    return out


def _load_evaluation(item: str | Path | Mapping[str, Any]) -> dict[str, Any] | None:
    if isinstance(item, Mapping):
        src = item.get("source")
        return _trim(item, Path(src).parent if src else None)
    p = Path(item)
    folder = p.parent if p.name == "metrics.json" else p
    data = _read_json(folder / "metrics.json")
    return _trim(data, folder) if isinstance(data, dict) else None


def _key(e: Mapping[str, Any]) -> tuple[str, str, str]:
    return (str(e.get("label", e.get("inputs", ""))), str(e.get("world", "")), str(e.get("source", "")))


def collect_evaluations(
    folder: Path, evaluations: Iterable[str | Path | Mapping[str, Any]] | None
) -> list[dict[str, Any]]:
    """The bundle's recorded evaluations (re-read where the source still exists), then ``evaluations``
    (folders with metrics.json, metrics.json paths, or summaries); one per (label, world, source)."""
    merged: dict[tuple[str, str, str], dict[str, Any]] = {}
    recorded = _read_json(folder / EVALUATIONS)
    for e in recorded if isinstance(recorded, list) else []:
        if not isinstance(e, dict):
            continue
        src = e.get("source")
        fresh = _load_evaluation(Path(src)) if src and Path(src).is_file() else None
        e = fresh or e
        merged[_key(e)] = e
    for item in evaluations or []:
        e = _load_evaluation(item)
        if e is not None:
            merged[_key(e)] = e
    return sorted(merged.values(), key=lambda e: (str(e.get("world")), str(e.get("label", ""))))


def _tensor_digest(path: Path) -> str:
    """A digest of a safetensors file's tensors (names, dtypes, shapes, values), not of its header's order."""
    from xfuzzy.bundle import load_tensors

    h = hashlib.sha256()
    for name, t in sorted(load_tensors(path).items()):
        h.update(f"{name}:{t.dtype}:{t.shape}".encode())
        h.update(np.ascontiguousarray(t).tobytes())
    return h.hexdigest()


def _find_cnn_metrics(cnn_folder: Path, run: Path | None) -> dict[str, Any] | None:
    """The CNN's metrics.json: in its folder, else the run's cnn_<kind>/ whose weights are the same bytes."""
    own = _read_json(cnn_folder / "metrics.json")
    if isinstance(own, dict):
        return own
    if run is None or not (cnn_folder / "weights.safetensors").is_file():
        return None
    digest = _tensor_digest(cnn_folder / "weights.safetensors")
    for cand in sorted(run.glob("cnn_*")):
        w = cand / "weights.safetensors"
        if w.is_file() and _tensor_digest(w) == digest:
            data = _read_json(cand / "metrics.json")
            return data if isinstance(data, dict) else None
    return None


def _find_dataset(path: Any, folder: Path) -> dict[str, Any] | None:
    if not path:
        return None
    p = Path(str(path))
    cands = [p, *(q / p.name for q in (folder.parent, folder.parent.parent, folder.parent.parent.parent))]
    for c in cands:
        m = _read_json(c / "manifest.json")
        if isinstance(m, dict):
            return m
    return None


# ------------------------------------------------------------------------------------------ corners
def _corners(world: Any) -> list[tuple[np.ndarray, str, float, str]]:
    """Every wall corner: (position, "inner" or "outer", angle in degrees, the wall's name).

    An inner (concave) corner is one the robot drives into (the arena's own corners, the concave
    vertices of an obstacle); an outer (convex) corner is one it drives round.
    """
    out: list[tuple[np.ndarray, str, float, str]] = []
    for ob in world.obstacles:
        poly = np.asarray(ob.polygon, dtype=float)
        area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
        for i in range(len(poly)):
            a, b, c = poly[i - 1], poly[i], poly[(i + 1) % len(poly)]
            u, v = b - a, c - b
            cross = u[0] * v[1] - u[1] * v[0]
            convex = (cross > 0) == (area > 0)
            cos = float(np.dot(-u, v) / (np.linalg.norm(u) * np.linalg.norm(v) + 1e-12))
            interior = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
            out.append((b, "outer" if convex else "inner", interior if convex else 360.0 - interior, ob.name))
    if world.outer_walls:
        x0, y0, x1, y1 = world.bounds
        for p in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
            out.append((np.array(p, dtype=float), "inner", 90.0, "arena"))
    return out


def failure_place(world: Any, pose: Sequence[float]) -> str:
    """Where a run ended, in words: the nearest corner within :data:`CORNER_RADIUS`, else a straight wall."""
    xy = np.asarray(pose[:2], dtype=float)
    best = None
    for p, kind, angle, name in _corners(world):
        d = float(np.linalg.norm(p - xy))
        if d <= CORNER_RADIUS and (best is None or d < best[0]):
            best = (d, kind, angle, name)
    if best is None:
        return "straight wall"
    d, kind, angle, name = best
    return f"{kind} corner ({angle:.0f} deg, {md(name)}) {d:.2f} m away"


def _corner_kind(place: str) -> str:
    return place.split(" ", 1)[0] if place.endswith("away") else "straight wall"


def _world(name: Any) -> Any:
    try:
        from sim2d import load_world

        return load_world(str(name))
    except Exception:  # a world that is not shipped and not a readable file: no corner analysis
        return None


# ------------------------------------------------------------------------------------------ sections
def _rule_table(model: Mapping[str, Any]) -> list[str]:
    labels = model.get("labels") or {}
    rows = labels.get("rows") or []
    if not rows:
        return []
    names = [a.get("input", "") for a in rows[0].get("antecedents", [])]
    body = []
    for r in rows:
        cells = [str(r.get("rule", ""))]
        for a in r.get("antecedents", []):
            cells.append(f"{md(a.get('label', ''))} ({_num(a.get('centre'), '.2f')}, {_num(a.get('width'), '.2f')})")
        cells.append(_num(r.get("consequent"), "+.3f"))
        body.append(cells)
    return _table(["rule", *[md(n) for n in names], "steer (rad/s)"], body)


def _details(folder: Path, model: Mapping[str, Any], fnn: Mapping[str, Any] | None) -> list[str]:
    kind = model.get("kind")
    meta = _meta(model)
    lines = ["## Model details", ""]
    lines.append(f"- **Kind**: `{md(kind)}` bundle, schema version {md(model.get('schema_version'))}, ")
    lines[-1] += f"written by {md(model.get('created_by', 'xfuzzy'))}."
    if kind == "hybrid":
        lines.append(f"- **Pipeline**: {md(model.get('pipeline', ''))}.")
    if kind == "cnn":
        cfg = model.get("config", {})
        lines.append(f"- **Architecture**: {md(model.get('architecture', ''))}.")
        lines.append(
            f"- **Input**: {md(cfg.get('image_size'))} x {md(cfg.get('image_size'))} RGB camera frames; "
            f"**output**: S1..S4 distances (m) by eq. 9, sentinel {md(cfg.get('sentinel'))} out of range "
            f"(max range {md(cfg.get('max_range'))} m)."
        )
    if fnn is not None:
        cfg = fnn.get("config", {})
        rng = cfg.get("input_range")
        lines.append(
            f"- **Fuzzy controller**: a zero-order TSK of {md(cfg.get('n_rules'))} rules over "
            f"{md(', '.join(cfg.get('input_names', [])))} (m) to {md(cfg.get('output_name', 'steer'))} (rad/s, "
            f"positive turns left); membership {md(cfg.get('membership_formula', cfg.get('membership', '')))}; "
            + (f"inputs clamped to [{_num(rng[0], 'g')}, {_num(rng[1], 'g')}] m." if rng else "inputs unclamped.")
        )
    if meta.get("inputs") is not None:
        lines.append(
            f"- **Inputs**: {md(meta.get('inputs'))}; trained in world {md(meta.get('trained_in', '-'))}, "
            f"seed {md(meta.get('seed', '-'))}."
        )
    if meta.get("initialised_from"):
        lines.append(f"- **Initialised from**: {md(meta['initialised_from'])} (not trained from scratch).")
    if fnn is not None and _rule_table(fnn):
        lines += ["", "Rule table (the paper's Table II: label (centre, width) in m per input):", ""]
        lines += _rule_table(fnn)
    return [*lines, ""]


def _intended_use(kind: Any) -> list[str]:
    what = {
        "tsk": "steer a differential-drive robot along the wall on its left from four lidar sector distances",
        "hybrid": "steer a differential-drive robot along the wall on its left from a camera image alone",
        "cnn": "estimate the four left lidar sector distances S1..S4 from one camera frame",
    }.get(str(kind), "control or perception in the sim2d worlds")
    return [
        "## Intended use",
        "",
        f"- **Primary use**: {what}, in the `sim2d` simulated worlds, for research and teaching on explainable "
        "hybrid CNN + fuzzy control (the rules can be read, exported to FuzzyLite/MATLAB, and explained).",
        "- **Users**: researchers, teachers and students reproducing or extending the paper.",
        "- **Out of scope**: real robots and people's safety (never validated outside the simulator); worlds, "
        "cameras, lighting or robots unlike the training ones (see the measured limitations below).",
        "",
    ]


def _training_data(model: Mapping[str, Any], training: Mapping[str, Any] | None, dataset: Any) -> list[str]:
    lines = ["## Training data", ""]
    if training:
        ro = training.get("config", {}).get("rollout", {})
        lines.append(
            f"- **Episodes** in world {md(training.get('world'))}: {md(ro.get('max_steps'))} steps from "
            f"{md(ro.get('n_starts'))} start poses of the world file and {md(ro.get('random_starts', 0))} random "
            f"starts beside the walls (seed {md(ro.get('start_seed', training.get('seed')))}); inputs "
            f"{md(training.get('inputs'))}, input mode {md(training.get('input_mode'))}. No recorded data set: "
            "the controller learns from its own closed-loop episodes."
        )
    if isinstance(dataset, dict):
        counts = dataset.get("counts", {})
        modes = counts.get("by_mode", {})
        settings = dataset.get("settings", {})
        cam = dataset.get("camera", {})
        world = dataset.get("world", {})
        lines.append(
            f"- **CNN data set**: {md(counts.get('frames', dataset.get('n')))} frames in "
            f"{md(counts.get('episodes', '-'))} episodes in world {md(world.get('name'))} (sha256 "
            f"{md(str(world.get('sha256', ''))[:12])}), seed {md(dataset.get('seed'))}, content sha256 "
            f"{md(str(dataset.get('content_sha256', ''))[:12])}."
        )
        if modes:
            lines.append(
                "- **Driving policies**: "
                + ", ".join(f"{md(k)} {_num(v, 'd')} frames" for k, v in modes.items())
                + f"; steering noise {md(settings.get('steer_noise'))}, target wall distance "
                f"{md(settings.get('target_range'))} m, start clearance {md(settings.get('start_clearance'))} m, "
                f"heading noise {md(settings.get('heading_noise_deg'))} deg."
            )
        if cam:
            lines.append(
                f"- **Appearance**: camera {md(cam.get('width'))}x{md(cam.get('height'))}, field of view "
                f"{md(cam.get('fov_deg'))} deg, yawed {md(cam.get('yaw_deg'))} deg left, light azimuth "
                f"{md(cam.get('light_azimuth_deg'))} deg, ambient {md(cam.get('ambient'))}; the floor tiles, wall "
                "and sky colours of the training world (one world, no appearance randomisation)."
            )
        split = counts.get("by_split", {})
        if split:
            lines.append(
                "- **Splits** (by episode): "
                + ", ".join(f"{md(k)} {_num(v.get('frames'), 'd')} frames" for k, v in split.items())
                + "."
            )
        bal = dataset.get("label_balance", {}).get("all", {})
        if bal:
            lines.append(
                "- **Share of frames with the sector in range**: "
                + ", ".join(f"{s} {_num(bal.get(s), '.3f')}" for s in SECTORS)
                + "."
            )
    elif model.get("kind") in ("cnn", "hybrid"):
        lines.append("- The CNN's data set manifest was not found next to the bundle.")
    if len(lines) == 2:
        lines.append("- Not recorded next to this bundle.")
    return [*lines, ""]


def _training(training: Mapping[str, Any] | None, history: Any, cnn: Mapping[str, Any] | None) -> list[str]:
    lines = ["## Training", ""]
    if training:
        pso = training.get("config", {}).get("pso", {})
        ro = training.get("config", {}).get("rollout", {})
        pressure = ro.get("pressure", {})
        chosen = training.get("chosen", {})
        ver = training.get("verification", [])
        lines.append(
            f"- **Optimiser**: MO-VBPSO, {md(pso.get('n_particles'))} particles x {md(pso.get('n_generations'))} "
            f"generations ({md(pso.get('mode', 'multi'))} mode), {_num(training.get('episode_evaluations'), 'd')} "
            f"episode evaluations in {_num(training.get('train_seconds'), '.1f')} s."
        )
        lines.append(
            f"- **Objectives**: f1 survival, f2 smoothness, f3 closeness (normalised); interpretability pressure "
            f"{'on' if pressure.get('enabled') else 'off'}."
        )
        lines.append(
            f"- **Result**: final s-metric {_num(training.get('final_s_metric'), '.4f')}, archive of "
            f"{_num(training.get('archive_size'), 'd')}; chosen candidate {md(chosen.get('archive_index'))} "
            f"({md(chosen.get('candidate'))}) with normalised objectives "
            f"{', '.join(_num(v, '.3f') for v in chosen.get('objectives', []))}; "
            f"{sum(bool(c.get('survived_all')) for c in ver)}/{len(ver)} verified candidates survive every start."
        )
        if training.get("selection_rule"):
            lines.append(f"- **Selection**: {md(training['selection_rule'])}.")
    if isinstance(history, dict) and history.get("budget"):
        lines.append(f"- **Budget**: {md(history['budget'])}.")
    if cnn:
        s = cnn.get("settings", {})
        lines.append(
            f"- **CNN**: {md(s.get('kind', cnn.get('kind')))}, optimiser {md(s.get('optimizer', 'Adam'))} "
            f"(learning rate {md(s.get('lr'))}, batch {md(s.get('batch_size'))}, alpha {md(s.get('alpha'))}), "
            f"{_num(cnn.get('epochs_run'), 'd')} of {_num(cnn.get('epochs_requested'), 'd')} epochs (best "
            f"{_num(cnn.get('best_epoch'), 'd')}{', stopped early' if cnn.get('stopped_early') else ''}) in "
            f"{_num(cnn.get('train_seconds'), '.1f')} s on {_num(cnn.get('threads'), 'd')} threads, seed "
            f"{md(s.get('seed'))}."
        )
    if len(lines) == 2:
        lines.append("- Not recorded next to this bundle (no training.json or metrics.json).")
    return [*lines, ""]


def _cnn_test(cnn: Mapping[str, Any] | None, test_only: Mapping[str, Any] | None) -> list[str]:
    t = (cnn or {}).get("test") or test_only
    if not t:
        return []
    rows = []
    for s in SECTORS:
        rows.append(
            [
                s,
                _num(t.get("label_accuracy", {}).get(s), ".4f"),
                _num(t.get("mae_in_range", {}).get(s), ".4f"),
                _num(t.get("eq9_mae_both_in_range", {}).get(s), ".4f"),
                _num(t.get("false_in_range", {}).get(s), "d"),
                _num(t.get("false_out_of_range", {}).get(s), "d"),
            ]
        )
    frames = t.get("frames")
    head = f"CNN on its test split ({_num(frames, 'd')} frames):" if frames else "CNN on its test split:"
    return [
        head,
        "",
        *_table(
            ["sector", "in/out accuracy", "MAE in range (m)", "eq. 9 MAE (m)", "false in range", "false out"], rows
        ),
        "",
    ]


def _evaluation(evals: list[dict[str, Any]], cnn: Any, test_only: Any) -> list[str]:
    lines = ["## Evaluation", ""]
    if not evals:
        lines += ["Not evaluated yet: `xfuzzy evaluate BUNDLE --world WORLD --out FOLDER` adds a row here.", ""]
    else:
        lines += [
            "Each row is one `metrics.json` (listed under Sources): every start pose of the world file, then random "
            "held-out starts drawn from a seed training did not use.",
            "",
        ]
        rows = []
        for e in evals:
            m = e.get("mean", {})
            rows.append(
                [
                    md(e.get("label", e.get("inputs", ""))),
                    md(e.get("world", "")),
                    f"{_num(e.get('survived'), 'd')}/{_num(e.get('starts'), 'd')}",
                    f"{_num(e.get('survived_held_out'), 'd')}/{_num(e.get('held_out_starts'), 'd')}",
                    _num(e.get("collisions"), "d"),
                    _num(e.get("lost_wall"), "d"),
                    _num(e.get("max_steps"), "d"),
                    _num(m.get("steps"), ".1f"),
                    _num(m.get("distance_along_wall"), ".2f"),
                    f"{_num(m.get('wall_distance_mean'), '.3f')} +- {_num(m.get('wall_distance_std'), '.3f')}",
                    _num(m.get("laps"), "+.2f"),
                ]
            )
        lines += _table(
            [
                "controller",
                "world",
                "survived",
                "held out survived",
                "collisions",
                "lost wall",
                "episode steps",
                "mean steps",
                "along wall (m)",
                "wall distance (m)",
                "laps",
            ],
            rows,
        )
        lines.append("")
        irows = []
        for e in evals:
            i = e.get("interpretability") or {}
            cov = i.get("coverage", {})
            irows.append(
                [
                    md(e.get("label", e.get("inputs", ""))),
                    md(e.get("world", "")),
                    _num(cov.get("0.1"), ".3f"),
                    _num(cov.get("0.5"), ".3f"),
                    _num(i.get("rules_used"), "d"),
                    _num(i.get("swing_rate_mean"), ".4f"),
                    _num(i.get("swing_rate_max"), ".4f"),
                    _num(i.get("mean_abs_change_mean"), ".4f"),
                    _num((i.get("distinguishability") or {}).get("max"), ".3f"),
                ]
            )
        lines += [
            "Interpretability measures on the visited inputs (`xfuzzy.fuzzy.interpretability`): coverage = share of "
            "inputs on which the strongest rule fires at least 0.1 / 0.5; swings = share of steps whose command "
            "crosses +-0.1 rad/s; distinguishability = largest Jaccard overlap of two memberships of one input.",
            "",
            *_table(
                [
                    "controller",
                    "world",
                    "coverage 0.1",
                    "coverage 0.5",
                    "rules used",
                    "swings (mean)",
                    "swings (worst run)",
                    "mean abs change (rad/s)",
                    "distinguishability",
                ],
                irows,
            ),
            "",
        ]
        prows = []
        for e in evals:
            p = e.get("on_policy")
            if not p:
                continue
            prows.append(
                [
                    md(e.get("label", e.get("inputs", ""))),
                    md(e.get("world", "")),
                    _num(p.get("steps"), "d"),
                    " / ".join(_num(v, ".4f") for v in p.get("agreement", [])),
                    " / ".join(_num(v, ".4f") for v in p.get("in_range_mae", [])),
                ]
            )
        if prows:
            lines += [
                "On-policy CNN accuracy: the CNN on the frames its own controller produced, against the lidar "
                "at the same poses (S1 / S2 / S3 / S4):",
                "",
                *_table(["controller", "world", "steps", "in/out agreement", "in-range MAE (m)"], prows),
                "",
            ]
    lines += _cnn_test(cnn, test_only)
    return lines


def _limitations(evals: list[dict[str, Any]], cnn: Any, test_only: Any) -> list[str]:
    lines = ["## Known limitations (measured)", ""]
    counts: dict[str, int] = {}
    worlds: dict[str, Any] = {}
    for e in evals:
        runs = e.get("runs", [])
        failed = [(k, r) for k, r in enumerate(runs) if not r.get("survived")]
        if not failed:
            lines.append(
                f"- {md(e.get('label', ''))} in {md(e.get('world', ''))}: survived all {_num(e.get('starts'), 'd')} "
                f"starts of {_num(e.get('max_steps'), 'd')} steps."
            )
            continue
        name = str(e.get("world", ""))
        if name not in worlds:
            worlds[name] = _world(name)
        places = []
        for k, r in failed:
            why = "collision" if r.get("collision") else ("lost the wall" if r.get("lost_wall") else "ended")
            where = failure_place(worlds[name], r["final_pose"]) if worlds[name] and r.get("final_pose") else None
            if where:
                counts[_corner_kind(where)] = counts.get(_corner_kind(where), 0) + 1
            places.append(
                f"start {k} ({md(r.get('start_kind', ''))}): {why} at step {_num(r.get('steps'), 'd')}"
                + (f" near {where}" if where else "")
            )
        lines.append(
            f"- {md(e.get('label', ''))} in {md(e.get('world', ''))}: failed {len(failed)}/{len(runs)} starts; "
            + "; ".join(places[:6])
            + ("; ..." if len(places) > 6 else "")
            + "."
        )
    if counts:
        lines.append(
            "- **Where the failures happen** (nearest wall corner within "
            f"{CORNER_RADIUS:g} m of the final pose): "
            + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items()))
            + ". An inner corner is one the robot drives into (a wall ahead), an outer one it drives round."
        )
    for e in evals:
        i = e.get("interpretability") or {}
        d = (i.get("distinguishability") or {}).get("max")
        if isinstance(d, float) and d > 0.8:
            lines.append(
                f"- Two memberships of one input overlap with Jaccard {d:.2f} (distinguishability): their labels "
                "read alike, so the rule table is less distinct than its labels suggest."
            )
            break
    for e in evals:
        p = e.get("on_policy") or {}
        low = [f"{s} {v:.3f}" for s, v in zip(SECTORS, p.get("agreement", []), strict=False) if v < 0.95]
        if low:
            lines.append(
                f"- The CNN's in/out-of-range call agrees with the lidar on under 95% of the steps in "
                f"{md(e.get('world', ''))}: {', '.join(low)}."
            )
    t = (cnn or {}).get("test") or test_only or {}
    acc = t.get("label_accuracy", {})
    if acc:
        worst = min(SECTORS, key=lambda s: acc.get(s, 1.0))
        lines.append(f"- The CNN's weakest sector on the test split is {worst} (accuracy {acc.get(worst, 1.0):.4f}).")
    if not evals:
        lines.append("- No evaluation recorded yet, so no measured limitation; see Evaluation.")
    lines.append(
        "- Only simulated worlds; trained in one world, one robot model, one camera and one lighting; a world "
        "with corner types or appearance the training world lacks should be evaluated before use."
    )
    return [*lines, ""]


def _deviations(model: Mapping[str, Any], training: Any, cnn: Any) -> list[str]:
    meta = _meta(model)
    lines = [
        "## Deviations from the paper",
        "",
        'The full list, with reasons, is `docs/method.md` ("Deviations from the paper, and why") in the xfuzzy '
        "source. For this bundle:",
        "",
    ]
    mode = meta.get("input_mode") or (training or {}).get("input_mode")
    if mode == "saturate":
        lines.append(
            "- Inputs saturate at the lidar range (3 m) instead of the paper's sentinel 10 reaching the rules."
        )
    elif mode == "sentinel":
        lines.append("- Inputs in the paper's form (the sentinel 10 reaches the rules).")
    pressure = meta.get("interpretability_pressure") or {}
    if pressure.get("enabled"):
        lines.append(
            "- Objectives scaled by an interpretability pressure (coverage target "
            f"{_num(pressure.get('coverage_target'), 'g')}, swing target {_num(pressure.get('swing_target'), 'g')}); "
            "not in the paper."
        )
    if training:
        pso = training.get("config", {}).get("pso", {})
        ro = training.get("config", {}).get("rollout", {})
        if (pso.get("n_particles"), pso.get("n_generations"), ro.get("max_steps")) != (50, 200, 2000):
            lines.append(
                f"- Budget {md(pso.get('n_particles'))} particles x {md(pso.get('n_generations'))} generations x "
                f"{md(ro.get('max_steps'))} steps (the paper: 50 x 200 x 2000)."
            )
        if (ro.get("objectives") or {}).get("guard"):
            lines.append("- f2 and f3 divide by max(|x|, 0.05) (guarded) instead of the exact eq. 11-12.")
    if meta.get("initialised_from"):
        lines.append(f"- Swarm seeded from {md(meta['initialised_from'])} (the paper trains the hybrid from scratch).")
    if cnn:
        s = cnn.get("settings", {})
        if s.get("lr") is not None and s.get("lr") != 1e-4:
            lines.append(f"- CNN learning rate {md(s.get('lr'))} (the paper: 1e-4) for a short demo budget.")
        if s.get("target") == "masked":
            lines.append("- Out-of-range sectors are masked out of the regression loss (the classifier decides them).")
    if model.get("kind") in ("cnn", "hybrid"):
        lines.append("- The camera is yawed 45 degrees left (a forward camera cannot see S1).")
    return [*lines, ""]


def _cite() -> list[str]:
    return [
        "## How to cite",
        "",
        f"- The method: *{PAPER}*; cite the authors' paper for the method.",
        f"- This implementation: xfuzzy {xfuzzy.__version__}, an independent implementation and extension (not the "
        "authors' code), with this bundle's `model.json` for the exact configuration.",
        "",
        "```bibtex",
        "@software{xfuzzy,",
        "  title   = {xfuzzy: explainable hybrid CNN + fuzzy (TSK) wall following},",
        f"  version = {{{xfuzzy.__version__}}},",
        "  note    = {independent implementation of the paper cited above}",
        "}",
        "```",
        "",
    ]


def _href(path: str) -> str:
    """A relative path as a link target: percent-encoded, so spaces, brackets or markup cannot end it."""
    return quote(path, safe="/.-_~")


def _report_section(folder: Path, report: Path | None) -> list[str]:
    if report is None or not report.is_file():
        return []
    rel = Path(os.path.relpath(report, folder)).as_posix()
    lines = ["## Explanation report", "", f"Open [the report]({_href(rel)}) (`xfuzzy explain`) in a browser.", ""]
    assets = report.parent / "assets"
    for name, caption in REPORT_FIGURES:
        if (assets / name).is_file():
            src = Path(os.path.relpath(assets / name, folder)).as_posix()
            lines += [f"![{caption}]({_href(src)})", ""]
    return lines


def _sources(folder: Path, used: Sequence[Path], evals: list[dict[str, Any]]) -> list[str]:
    lines = ["## Sources of this card", ""]
    for p in used:
        lines.append(f"- {md(Path(os.path.relpath(p, folder)).as_posix())}")
    for e in evals:
        if e.get("source"):
            lines.append(f"- {md(Path(os.path.relpath(e['source'], folder)).as_posix())} (evaluation)")
    lines += [
        "",
        f"Regenerated by `xfuzzy.modelcard.write_model_card`; the evaluations are kept in `{EVALUATIONS}`.",
        "",
    ]
    return lines


# ------------------------------------------------------------------------------------------ public
def render_model_card(
    bundle_folder: str | Path,
    evaluations: Sequence[dict[str, Any]] = (),
    *,
    report: str | Path | None = None,
) -> str:
    """The model card of the bundle at ``bundle_folder`` as Markdown (see the module docstring)."""
    folder = Path(bundle_folder)
    model = read_model_json(folder)
    kind = model.get("kind")
    run = _run_root(folder)
    used = [folder / "model.json"]
    fnn: dict[str, Any] | None = None
    if kind == "tsk":
        fnn = dict(model)
    elif kind == "hybrid" and (folder / "fnn" / "model.json").is_file():
        fnn = read_model_json(folder / "fnn")
        used.append(folder / "fnn" / "model.json")
    training = _read_json(folder.parent / "training.json") if kind in ("tsk", "hybrid") else None
    if isinstance(training, dict):
        used.append(folder.parent / "training.json")
    else:
        training = None
    history = _read_json(folder.parent / "history.json") if training else None
    if isinstance(history, dict):
        used.append(folder.parent / "history.json")
    cnn_folder = folder if kind == "cnn" else folder / "cnn" if kind == "hybrid" else None
    cnn = test_only = dataset = None
    if cnn_folder is not None:
        cnn = _find_cnn_metrics(cnn_folder, run)
        cnn_model = model if kind == "cnn" else _read_json(cnn_folder / "model.json") or {}
        cmeta = cnn_model.get("metadata") or {}
        test_only = cmeta.get("test")
        dataset = _find_dataset((cnn or {}).get("dataset") or cmeta.get("dataset"), folder)
    label = bundle_label(folder, model)
    evals = list(evaluations)
    lines = [
        f"# Model card: {md(label)}",
        "",
        f"A `{md(kind)}` bundle of xfuzzy (explainable hybrid CNN + fuzzy wall following). Every number below is "
        "read from this bundle's files and the files next to it (listed under Sources), in the sections of "
        "Mitchell et al. 2019, *Model Cards for Model Reporting*.",
        "",
    ]
    lines += _details(folder, model, fnn)
    lines += _intended_use(kind)
    lines += _training_data(model, training, dataset)
    lines += _training(training, history, cnn)
    lines += _evaluation(evals, cnn, test_only)
    lines += _limitations(evals, cnn, test_only)
    lines += _deviations(model, training, cnn)
    lines += [
        "## Ethical considerations",
        "",
        "- A simulated wall follower: no personal data. Do not put it on a robot near people without a "
        "separate safety case; survival here is measured in simulation only.",
        "",
    ]
    lines += _cite()
    lines += _report_section(folder, Path(report) if report else None)
    lines += _sources(folder, used, evals)
    return "\n".join(lines).rstrip() + "\n"


def write_model_card(
    bundle_folder: str | Path,
    evaluations: Iterable[str | Path | Mapping[str, Any]] | None = None,
    *,
    report: str | Path | None = None,
) -> Path:
    """Write (or rewrite) ``README.md`` in ``bundle_folder``; return its path.

    ``evaluations``: evaluation folders (each with ``metrics.json``), ``metrics.json`` paths or evaluation
    summaries (``xfuzzy.control.evaluate.evaluate``), added to those already recorded in the bundle's
    ``evaluations.json``; ``None`` also looks them up in the demo run folder that holds the bundle
    (:func:`run_evaluations`). ``report``: the ``index.html`` of an explanation report to link, with its
    figures; ``None`` keeps the one recorded before, if it still exists.
    """
    folder = Path(bundle_folder)
    if evaluations is None:
        evaluations = run_evaluations(folder)
    evals = collect_evaluations(folder, evaluations)
    recorded = _read_json(folder / ".modelcard.json")
    if report is None and isinstance(recorded, dict) and recorded.get("report"):
        old = folder / str(recorded["report"])
        report = old if old.is_file() else None
    text = render_model_card(folder, evals, report=report)
    write_json_atomic(folder / EVALUATIONS, evals)
    if report is not None:
        write_json_atomic(folder / ".modelcard.json", {"report": os.path.relpath(report, folder)})
    write_text_atomic(folder / CARD, text)
    return folder / CARD


def bundles_in(target: str | Path) -> list[Path]:
    """The bundles a target names: itself, its ``bundle/``, or every bundle of a demo run folder."""
    t = Path(target)
    if (t / "model.json").is_file():
        return [t]
    if (t / "bundle" / "model.json").is_file():
        return [t / "bundle"]
    found = [p.parent for p in sorted(t.glob("*/model.json"))]
    found += [p.parent for p in sorted(t.glob("*/bundle/model.json"))]
    found += [p.parent for p in sorted(t.glob("generalisation/*/bundle/model.json"))]
    return found


def refresh(
    target: str | Path,
    *,
    evaluation: str | Path | Mapping[str, Any] | None = None,
    report: str | Path | None = None,
) -> list[Path]:
    """Rewrite the model card of every bundle ``target`` names (a bundle, a training folder or a demo run
    folder), adding ``evaluation`` (a folder with metrics.json) and linking ``report`` (an index.html).

    ``xfuzzy evaluate`` calls it with the evaluation it wrote, ``xfuzzy explain`` with the report; the
    report of a run folder is linked from every bundle of the run. Returns the cards written.
    """
    cards = []
    for folder in bundles_in(target):
        extra = [evaluation] if evaluation is not None else []
        cards.append(write_model_card(folder, [*run_evaluations(folder), *extra], report=report))
    return cards


def write_run_cards(run: str | Path, *, report: str | Path | None = None) -> list[Path]:
    """The model card of every bundle a demo run wrote (``xfuzzy.pipeline.run_demo`` calls it at the end)."""
    return refresh(run, report=report)


def _unescape(cell: str) -> str:
    text = re.sub(r"\\(.)", r"\1", cell.strip())
    for k, v in _ENTITIES.items():
        text = text.replace(v, k)
    return text


def card_tables(text: str, section: str) -> list[list[dict[str, str]]]:
    """The Markdown tables under ``## section`` of a card, each a list of rows {header: unescaped cell}."""
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0] if f"## {section}\n" in text else ""
    tables: list[list[dict[str, str]]] = []
    block: list[list[str]] = []
    for line in [*body.splitlines(), ""]:
        if line.startswith("| "):
            block.append(re.split(r"(?<!\\)\|", line.strip()[1:-1]))
        elif block:
            header = [_unescape(c) for c in block[0]]
            tables.append([dict(zip(header, (_unescape(c) for c in row), strict=True)) for row in block[2:]])
            block = []
    return tables


def verify_model_card(bundle_folder: str | Path) -> list[str]:
    """Every number of the card's evaluation table that differs from its source ``metrics.json`` (re-read
    from disk), and every row without a source; an empty list when the card agrees with the files."""
    folder = Path(bundle_folder)
    text = (folder / CARD).read_text(encoding="utf-8")
    recorded = _read_json(folder / EVALUATIONS) or []
    sources = {(str(e.get("label", e.get("inputs", ""))), str(e.get("world", ""))): e.get("source") for e in recorded}
    problems = []
    tables = card_tables(text, "Evaluation")
    for row in tables[0] if tables and "survived" in tables[0][0] else []:
        src = sources.get((row["controller"], row["world"]))
        data = _read_json(Path(src)) if src else None
        if not isinstance(data, dict):
            problems.append(f"{row['controller']} in {row['world']}: no metrics.json behind the row")
            continue
        m = data["mean"]
        want = {
            "survived": f"{data['survived']}/{data['starts']}",
            "held out survived": f"{data['survived_held_out']}/{data['held_out_starts']}",
            "collisions": str(data["collisions"]),
            "lost wall": str(data["lost_wall"]),
            "mean steps": f"{m['steps']:.1f}",
            "along wall (m)": f"{m['distance_along_wall']:.2f}",
        }
        for k, v in want.items():
            if row.get(k) != v:
                problems.append(f"{row['controller']} in {row['world']}: {k} {row.get(k)} != {v} in {src}")
    return problems
