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

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from xfuzzy.bundle import read_model_json, write_json_atomic, write_text_atomic
from xfuzzy.modelcard.controller import simplification_section
from xfuzzy.modelcard.limitations import _deviations, _limitations, failure_place
from xfuzzy.modelcard.sections import (
    _cite,
    _details,
    _evaluation,
    _intended_use,
    _report_section,
    _sources,
)
from xfuzzy.modelcard.sources import (
    CARD,
    EVALUATIONS,
    _find_cnn_metrics,
    _find_dataset,
    _read_json,
    _run_root,
    bundle_label,
    collect_evaluations,
    run_evaluations,
)
from xfuzzy.modelcard.text import card_tables, md
from xfuzzy.modelcard.training import _training, _training_data

__all__ = [
    "CARD",
    "EVALUATIONS",
    "bundle_label",
    "bundles_in",
    "card_tables",
    "collect_evaluations",
    "failure_place",
    "md",
    "refresh",
    "refresh_quietly",
    "render_model_card",
    "run_evaluations",
    "verify_model_card",
    "write_model_card",
    "write_run_cards",
]


def _card_sources(folder: Path, model: Mapping[str, Any]) -> tuple[dict[str, Any], list[Path]]:
    """What a card reads beside ``model.json``: the FNN's model, training.json and history.json, the CNN's
    metrics, camera, test figures and data set manifest (``None`` where absent), and the files read."""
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
    cnn = test_only = dataset = camera = None
    if cnn_folder is not None:
        cnn = _find_cnn_metrics(cnn_folder, run)
        cnn_model = model if kind == "cnn" else _read_json(cnn_folder / "model.json") or {}
        cmeta = cnn_model.get("metadata") or {}
        camera = (cnn_model.get("input") or {}).get("camera")
        test_only = cmeta.get("test")
        dataset = _find_dataset((cnn or {}).get("dataset") or cmeta.get("dataset"), folder)
    found = {"fnn": fnn, "training": training, "history": history, "cnn": cnn, "test_only": test_only}
    return {**found, "dataset": dataset, "camera": camera}, used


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
    found, used = _card_sources(folder, model)
    fnn, training, history, cnn = found["fnn"], found["training"], found["history"], found["cnn"]
    test_only, dataset, camera = found["test_only"], found["dataset"], found["camera"]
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
    lines += simplification_section((fnn or {}).get("metadata"))
    lines += _evaluation(evals, cnn, test_only)
    lines += _limitations(evals, cnn, test_only)
    lines += _deviations(model, training, cnn, camera)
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
    found += [p.parent for p in sorted(t.glob("generalisation/*/seed*/bundle/model.json"))]  # one per seed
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


def refresh_quietly(
    target: str | Path,
    *,
    evaluation: str | Path | Mapping[str, Any] | None = None,
    report: str | Path | None = None,
) -> tuple[list[Path], str | None]:
    """:func:`refresh` for a command whose own work is done: (cards written, None), or ([], the reason) when
    the bundle cannot be written (a read-only folder) or read; the command reports it and still succeeds."""
    try:
        return refresh(target, evaluation=evaluation, report=report), None
    except (OSError, ValueError) as e:
        return [], str(e)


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
