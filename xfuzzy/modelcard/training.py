"""The model card's "Training data" and "Training" sections, each a list of Markdown lines from plain data
(the other sections: :mod:`xfuzzy.modelcard.sections`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from xfuzzy.fsio import OPTIONAL_CAMERA_FIELDS
from xfuzzy.modelcard.controller import generations_lines
from xfuzzy.modelcard.text import SECTORS, _num, md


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
        lines += _dataset_lines(dataset)
    elif model.get("kind") in ("cnn", "hybrid"):
        lines.append("- The CNN's data set manifest was not found next to the bundle.")
    if len(lines) == 2:
        lines.append("- Not recorded next to this bundle.")
    return [*lines, ""]


def _dataset_lines(dataset: Mapping[str, Any]) -> list[str]:
    """The CNN data set's lines: frames, worlds and hashes, drivers, policies, appearance, splits, balance."""
    lines: list[str] = []
    counts = dataset.get("counts", {})
    modes = counts.get("by_mode", {})
    settings = dataset.get("settings", {})
    cam = dataset.get("camera", {})
    if cam:
        cam = {**OPTIONAL_CAMERA_FIELDS, **cam}  # a data set recorded before a field existed
    worlds = dataset.get("worlds") or [dataset.get("world", {})]
    lines.append(
        f"- **CNN data set**: {md(counts.get('frames', dataset.get('n')))} frames in "
        f"{md(counts.get('episodes', '-'))} episodes in "
        + ("world " if len(worlds) == 1 else "worlds ")
        + ", ".join(f"{md(w.get('name'))} (sha256 {md(str(w.get('sha256', ''))[:12])})" for w in worlds)
        + f", seed {md(dataset.get('seed'))}, content sha256 {md(str(dataset.get('content_sha256', ''))[:12])}."
    )
    drivers = dataset.get("drivers") or []
    if drivers:
        lines.append(
            "- **Controllers that drove** (data aggregation): "
            + ", ".join(md(d.get("name", d) if isinstance(d, dict) else d) for d in drivers)
            + "."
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
            f"{md(cam.get('fov_deg'))} deg wide, vertical zoom {md(cam.get('vertical_zoom'))}, supersample "
            f"{md(cam.get('supersample'))}, yawed {md(cam.get('yaw_deg'))} deg left, light azimuth "
            f"{md(cam.get('light_azimuth_deg'))} deg, ambient {md(cam.get('ambient'))}; "
            + _looks_line(dataset.get("looks"))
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
    return lines


def _looks_line(looks: Any) -> str:
    """What the data set's looks were: the worlds' own colours, or a share drawn from ranges."""
    share = looks.get("share_drawn") if isinstance(looks, dict) else None
    if not share:
        return "the floor tiles, wall and sky colours of the training world files (no appearance randomisation)."
    return (
        f"{_num(100 * float(share), '.0f')}% of the episodes in a look drawn from the documented ranges of "
        "sim2d.appearance (floor, walls, sky, light), the rest in the world files' own colours."
    )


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
        lines += generations_lines(training.get("generations"))
    if isinstance(history, dict) and history.get("budget"):
        lines.append(f"- **Budget**: {md(history['budget'])}.")
    if cnn:
        lines += _cnn_training_lines(cnn)
    if len(lines) == 2:
        lines.append("- Not recorded next to this bundle (no training.json or metrics.json).")
    return [*lines, ""]


def _cnn_training_lines(cnn: Mapping[str, Any]) -> list[str]:
    """The CNN's training lines: optimiser, epochs, arithmetic, colour augmentation, fine-tuning."""
    lines: list[str] = []
    s = cnn.get("settings", {})
    lines.append(
        f"- **CNN**: {md(s.get('kind', cnn.get('kind')))}, optimiser {md(s.get('optimizer', 'Adam'))} "
        f"(learning rate {md(s.get('lr'))}, batch {md(s.get('batch_size'))}, alpha {md(s.get('alpha'))}), "
        f"{_num(cnn.get('epochs_run'), 'd')} of {_num(cnn.get('epochs_requested'), 'd')} epochs (best "
        f"{_num(cnn.get('best_epoch'), 'd')}{', stopped early' if cnn.get('stopped_early') else ''}) in "
        f"{_num(cnn.get('train_seconds'), '.1f')} s on {_num(cnn.get('threads'), 'd')} threads, seed "
        f"{md(s.get('seed'))}, "
        + (
            f"{md(s['precision'])} arithmetic"
            + (" (autocast; weights, optimiser and loss in fp32)" if s["precision"] == "bf16" else "")
            if s.get("precision")
            else "fp32 arithmetic (trained before the precision was recorded)"
        )
        + "."
    )
    aug = s.get("color_augment")
    lines.append(
        "- **Colour augmentation** of the CNN's batches: "
        + (
            f"on (share {md(aug.get('probability'))}, channel order, gains {md(aug.get('gain'))}, saturation "
            f"{md(aug.get('saturation'))}, brightness {md(aug.get('brightness'))}; xfuzzy.vision.augment)."
            if isinstance(aug, dict)
            else "off (the rendered frames as they are)."
        )
    )
    if s.get("initialised_from"):
        lines.append(f"- **CNN fine-tuned** from a network with weights sha256 {md(str(s['initialised_from'])[:12])}.")
    return lines
