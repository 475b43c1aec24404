"""Matplotlib figures drawn from plain data (lists and arrays), for the CLI and the report.

Every string drawn (titles, labels, legends, rule and input names) is plain text: ``$`` and TeX
specials show as written (:func:`sim2d.plots.plain_text`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sim2d.plots import legend_label, plain_text


def _save(fig: plt.Figure, path: str | Path, dpi: int) -> Path:
    """Lay out, write as PNG and close a figure."""
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


@plain_text()
def s_metric_figure(curves: Mapping[str, Sequence[float]], path: str | Path, title: str = "s-metric") -> Path:
    """Save the s-metric (hypervolume) per generation of one or more runs as a PNG."""
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for label, values in curves.items():
        ax.plot(np.arange(len(values)), values, marker="o", ms=2.5, lw=1.2, label=legend_label(label))
    ax.set_xlabel("generation")
    ax.set_ylabel("hypervolume of the archive")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if len(curves) > 1:
        ax.legend(fontsize=8)
    return _save(fig, path, 110)


@plain_text()
def pareto_figure(objectives: np.ndarray, chosen: int | None, path: str | Path, names: Sequence[str]) -> Path:
    """Save pairwise scatter plots of an archive's objectives (K, 3), the chosen member highlighted."""
    obj = np.asarray(objectives)
    pairs = [(0, 1), (0, 2), (1, 2)]
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.2))
    for ax, (i, j) in zip(axes, pairs, strict=True):
        ax.scatter(obj[:, i], obj[:, j], s=12, alpha=0.7)
        if chosen is not None:
            ax.scatter(obj[chosen, i], obj[chosen, j], s=60, marker="*", color="crimson", label="chosen")
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
        ax.grid(alpha=0.3)
    if chosen is not None:
        axes[0].legend(fontsize=8)
    fig.suptitle("final archive (normalised objectives)", fontsize=10)
    return _save(fig, path, 110)


@plain_text()
def membership_figure(
    x: np.ndarray,
    degrees: np.ndarray,
    input_names: Sequence[str],
    rule_labels: Sequence[Sequence[str]],
    path: str | Path,
    bands: Sequence[tuple[str, float, float]] = (),
) -> Path:
    """Membership functions per input: ``degrees`` (n_inputs, R, G) over the grid ``x`` (G,).

    ``rule_labels[j][i]`` labels rule i's curve on input j (e.g. "R3 S(1.2, 0.5)"); ``bands`` are
    shaded linguistic ranges (name, low, high).
    """
    n = len(input_names)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 4.2), sharey=True, squeeze=False)
    colours = plt.get_cmap("tab10")
    for j, ax in enumerate(axes[0]):
        for name, lo, hi in bands:
            ax.axvspan(max(lo, float(x[0])), min(hi, float(x[-1])), alpha=0.06, color="k")
            ax.text((max(lo, float(x[0])) + min(hi, float(x[-1]))) / 2, 1.04, name, ha="center", fontsize=7)
        for i in range(degrees.shape[1]):
            ax.plot(x, degrees[j, i], color=colours(i % 10), lw=1.1, label=legend_label(rule_labels[j][i]))
        ax.set_title(input_names[j], fontsize=9)
        ax.set_xlabel("distance (m)")
        ax.set_ylim(0, 1.1)
        ax.legend(fontsize=5.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    axes[0][0].set_ylabel("membership")
    return _save(fig, path, 100)


@plain_text()
def firing_figure(
    strengths: np.ndarray,
    steer: np.ndarray,
    path: str | Path,
    rule_names: Sequence[str],
    log10_strongest: np.ndarray | None = None,
    levels: Sequence[float] = (),
) -> Path:
    """Heat map of normalised firing strengths (T, R) over time, the strongest rule's raw firing (log10, if
    given, with horizontal lines at ``levels``), and the steering below."""
    t = np.arange(len(steer))
    rows = 3 if log10_strongest is not None else 2
    ratios = [2.2, 1, 1][:rows]
    fig, axes = plt.subplots(rows, 1, figsize=(9, 1.6 + 1.3 * rows), sharex=True, gridspec_kw={"height_ratios": ratios})
    a1, a2 = axes[0], axes[-1]
    im = a1.imshow(strengths.T, aspect="auto", origin="lower", cmap="viridis", vmin=0, vmax=1, interpolation="nearest")
    a1.set_yticks(range(len(rule_names)), rule_names, fontsize=7)
    a1.set_ylabel("rule")
    fig.colorbar(im, ax=a1, fraction=0.03, pad=0.01, label="normalised firing")
    if log10_strongest is not None:
        a3 = axes[1]
        a3.plot(t, log10_strongest, lw=0.9, color="#3b6fb6")
        for level in levels:
            a3.axhline(np.log10(level), color="#b42318", lw=0.7, ls="--")
            a3.text(0, np.log10(level), f" {level:g}", color="#b42318", fontsize=7, va="bottom")
        a3.set_ylabel("log10 max raw\nfiring", fontsize=8)
    a2.plot(t, steer, lw=0.9, color="k")
    a2.axhline(0, color="0.6", lw=0.6)
    a2.set_ylabel("steer (rad/s)")
    a2.set_xlabel("control step")
    return _save(fig, path, 100)


@plain_text()
def saliency_grid(
    images: np.ndarray,
    maps: np.ndarray,
    column_titles: Sequence[str],
    path: str | Path,
    excluded_rows: int = 0,
    title: str = "",
    row_titles: Sequence[str] | None = None,
    cmap: str = "inferno",
    symmetric: bool = False,
) -> Path:
    """The paper's grid (Figs. 7-9): first column the image, then one map per output column.

    ``images`` (K, H, W, 3) uint8, ``maps`` (K, O, H, W) with NaN where excluded; the excluded sky rows
    are hatched grey so that a reader sees they were left out, not cropped. ``symmetric`` centres the
    colour scale on 0 (for signed maps).
    """
    k, o = maps.shape[:2]
    fig, axes = plt.subplots(k, o + 1, figsize=(1.45 * (o + 1), 1.5 * k + 0.5), squeeze=False)
    for r in range(k):
        axes[r][0].imshow(images[r], interpolation="nearest")
        if row_titles is not None:
            axes[r][0].set_ylabel(row_titles[r], fontsize=6)
        for c in range(o):
            m = np.asarray(maps[r, c], dtype=float)
            ax = axes[r][c + 1]
            ax.imshow(images[r], interpolation="nearest", alpha=0.35)
            finite = m[np.isfinite(m)]
            if symmetric:  # signed maps: the colour's side of the centre is the sign
                vmax = float(np.abs(finite).max()) if finite.size and np.abs(finite).max() > 0 else 1.0
                vmin = -vmax
            else:
                vmax = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
                vmin = float(min(finite.min(), 0.0)) if finite.size else 0.0
            ax.imshow(np.ma.masked_invalid(m), cmap=cmap, alpha=0.75, vmin=vmin, vmax=vmax, interpolation="nearest")
            if excluded_rows:
                ax.axhspan(-0.5, excluded_rows - 0.5, facecolor="0.75", edgecolor="0.45", hatch="///", lw=0)
    for c, name in enumerate(["image", *column_titles]):
        axes[0][c].set_title(name, fontsize=7)
    for ax in np.ravel(axes):
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path, 100)


@plain_text()
def curves_figure(
    curves: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    path: str | Path,
    xlabel: str,
    ylabel: str,
    title: str,
) -> Path:
    """Line plot of named (x, y) curves."""
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for name, (x, y) in curves.items():
        ax.plot(x, y, lw=1.3, label=legend_label(name))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path, 100)


def _outline(ax: plt.Axes, mask: np.ndarray, colour: str, style: str) -> None:
    if np.asarray(mask).any():
        ax.contour(np.asarray(mask, dtype=float), levels=[0.5], colors=colour, linewidths=0.9, linestyles=style)


@plain_text()
def evidence_figure(
    images: np.ndarray,
    face: np.ndarray,
    foot: np.ndarray,
    columns: Sequence[tuple[str, np.ndarray]],
    path: str | Path,
    excluded_rows: int = 0,
    row_titles: Sequence[str] | None = None,
    title: str = "",
) -> Path:
    """Frames (F, H, W, 3) with the outlines of their evidence masks (``face`` solid, ``foot`` dashed,
    (F, H, W) bool) over each method's relevance map: ``columns`` (title, (F, H, W), NaN where excluded)."""
    f = len(images)
    fig, axes = plt.subplots(f, len(columns) + 1, figsize=(1.45 * (len(columns) + 1), 1.5 * f + 0.6), squeeze=False)
    for r in range(f):
        ax = axes[r][0]
        ax.imshow(images[r], interpolation="nearest")
        _outline(ax, face[r], "red", "solid")
        _outline(ax, foot[r], "yellow", "dashed")
        if row_titles is not None:
            ax.set_ylabel(row_titles[r], fontsize=6)
        for c, (_, values) in enumerate(columns, start=1):
            m = np.asarray(values[r], dtype=float)
            finite = m[np.isfinite(m)]
            top = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
            ax = axes[r][c]
            ax.imshow(np.ma.masked_invalid(m), cmap="magma", vmin=0, vmax=top, interpolation="nearest")
            _outline(ax, face[r], "cyan", "solid")
            _outline(ax, foot[r], "lime", "dashed")
            if excluded_rows:
                ax.axhspan(-0.5, excluded_rows - 0.5, facecolor="0.75", edgecolor="0.45", hatch="///", lw=0)
    for c, name in enumerate(["image", *(t for t, _ in columns)]):
        axes[0][c].set_title(name, fontsize=6)
    for ax in np.ravel(axes):
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=8)
    return _save(fig, path, 100)


@plain_text()
def randomisation_figure(
    steps: Sequence[str],
    panels: Mapping[str, Mapping[str, tuple[Sequence[float], Sequence[float]]]],
    threshold: float,
    path: str | Path,
) -> Path:
    """The randomisation test's curves: per panel (a CNN's head), per method, the mean and spread of the
    rank correlation with the trained network's maps after each cumulative re-initialisation step."""
    n = max(len(panels), 1)
    fig, axes = plt.subplots(1, n, figsize=(4.4 * n, 3.3), squeeze=False)
    for ax, (name, curves) in zip(axes[0], panels.items(), strict=False):
        for label, (mean, std) in curves.items():
            ax.errorbar(range(len(steps)), mean, yerr=std, label=legend_label(label), capsize=2, marker="o", ms=3)
        ax.axhline(threshold, color="grey", ls="--", lw=0.8)
        ax.set_xticks(range(len(steps)), list(steps), rotation=30, fontsize=7)
        ax.set_ylim(-0.3, 1.05)
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("Spearman rho with the trained maps", fontsize=8)
        ax.set_xlabel("layers re-initialised (cumulative, top down)", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path, 100)


def frame_png(image: np.ndarray, overlay: np.ndarray | None = None, scale: int = 4) -> bytes:
    """A camera frame (H, W, 3) uint8 as PNG bytes, upscaled, optionally blended with a heat map (H, W)."""
    import io

    img = np.repeat(np.repeat(np.asarray(image, dtype=float) / 255.0, scale, axis=0), scale, axis=1)
    if overlay is not None:
        m = np.nan_to_num(np.asarray(overlay, dtype=float), nan=0.0)
        top = m.max()
        m = m / top if top > 0 else m
        heat = plt.get_cmap("inferno")(np.repeat(np.repeat(m, scale, axis=0), scale, axis=1))[..., :3]
        img = 0.45 * img + 0.55 * heat
    buf = io.BytesIO()
    plt.imsave(buf, np.clip(img, 0, 1), format="png")
    return buf.getvalue()


@plain_text()
def surface_figure(surface: Mapping[str, object], path: str | Path, title: str = "") -> Path:
    """Save a control surface (``xfuzzy.explain.surface.Surface.to_dict()``'s form) as a heat map with
    contour lines, the steering's zero line in black and the visited states on top, coloured by the
    rule that decided them."""
    x = np.asarray(surface["x"], dtype=float)
    y = np.asarray(surface["y"], dtype=float)
    steer = np.asarray(surface["steer"], dtype=float)  # steer[i][j] at x[i], y[j]
    xn, yn = str(surface["x_name"]), str(surface["y_name"])
    fig, ax = plt.subplots(figsize=(5.6, 4.4))
    bound = float(np.max(np.abs(steer))) or 1.0
    mesh = ax.pcolormesh(x, y, steer.T, cmap="coolwarm_r", vmin=-bound, vmax=bound, shading="auto")
    fig.colorbar(mesh, ax=ax, label="steer (rad/s, + turns left)")
    levels = np.linspace(-bound, bound, 9)
    ax.contour(x, y, steer.T, levels=levels, colors="0.35", linewidths=0.6)
    if steer.min() < 0 < steer.max():
        ax.contour(x, y, steer.T, levels=[0.0], colors="black", linewidths=1.4)
    visited = list(surface.get("visited") or [])  # type: ignore[call-overload]
    if visited:
        # a state beyond the grid (an unclamped controller's out-of-range sentinel) is drawn on its edge
        px = np.clip(np.array([v[xn] for v in visited], dtype=float), x[0], x[-1])
        py = np.clip(np.array([v[yn] for v in visited], dtype=float), y[0], y[-1])
        rules = np.array([v["rule"] for v in visited], dtype=int)
        cmap = plt.get_cmap("tab10")
        for r in np.unique(rules):
            on = rules == r
            ax.scatter(px[on], py[on], s=7, color=cmap((r - 1) % 10), edgecolors="white", linewidths=0.3,
                       label=f"rule {r} ({on.mean():.0%})")  # fmt: skip
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.28, 1.0), title="visited, deciding rule",
                  title_fontsize=7)  # fmt: skip
    fixed: Mapping[str, float] = surface.get("fixed") or {}  # type: ignore[assignment]
    held = ", ".join(f"{k} = {float(v):.2f} m" for k, v in fixed.items())
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(y[0], y[-1])
    ax.set_xlabel(f"{xn} (m)")
    ax.set_ylabel(f"{yn} (m)")
    ax.set_title(title or f"steering over {xn} and {yn}" + (f"\n{held}" if held else ""), fontsize=9)
    return _save(fig, path, 110)


@plain_text()
def why_figure(rules: Sequence[Mapping[str, float]], command: float, path: str | Path, title: str = "") -> Path:
    """Save each rule's contribution to one command (``why.json``'s ``decision.rules``) as horizontal bars
    that sum to the command (drawn as a line)."""
    numbers = [int(r["rule"]) for r in rules]
    contrib = np.array([float(r["contribution"]) for r in rules])
    firing = np.array([float(r["normalised"]) for r in rules])
    fig, ax = plt.subplots(figsize=(5.6, 0.32 * len(rules) + 1.2))
    colours = np.where(contrib >= 0, "#3b6fb6", "#c0504d")
    ax.barh(np.arange(len(rules)), contrib, color=colours)
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.axvline(command, color="black", lw=1.4, ls="--", label=f"command {command:+.3f} rad/s")
    ax.set_yticks(np.arange(len(rules)), [f"rule {n} (w {w:.2f})" for n, w in zip(numbers, firing, strict=True)])
    ax.invert_yaxis()
    ax.set_xlabel("contribution w_i a_i (rad/s, + turns left)")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title or "each rule's part of the command", fontsize=9)
    return _save(fig, path, 110)


@plain_text()
def counterfactual_figure(
    panels: Sequence[Mapping[str, object]], path: str | Path, reach: float = 2.0, title: str = ""
) -> Path:
    """Save a decision and its counterfactuals side by side: per panel a top view around the robot (its
    world drawn, the robot as a disc with its heading, the original pose dashed) and, where given, the
    camera frame below it.

    Args:
        panels: each ``world`` (``sim2d.World``), ``pose`` (3,), ``caption``, and optionally ``frame``
            (H, W, 3) uint8 and ``original`` (3,) (the pose before the change).
        path: the PNG to write.
        reach: half the side of each top view, m.
        title: the figure's title.

    Returns:
        ``path``.
    """
    from matplotlib.patches import Circle

    from sim2d.plots import draw_world

    framed = any(p.get("frame") is not None for p in panels)
    rows = 2 if framed else 1
    fig, axes = plt.subplots(rows, len(panels), figsize=(2.9 * len(panels), 2.9 * rows + 0.5), squeeze=False)
    for k, panel in enumerate(panels):
        ax = axes[0, k]
        draw_world(ax, panel["world"])  # type: ignore[arg-type]
        x, y, th = (float(v) for v in panel["pose"])  # type: ignore[attr-defined]
        original = panel.get("original")
        if original is not None:
            ox, oy, oth = (float(v) for v in original)  # type: ignore[attr-defined]
            ax.add_patch(Circle((ox, oy), 0.22, fill=False, ls="--", ec="0.4"))
            ax.plot([ox, ox + 0.4 * np.cos(oth)], [oy, oy + 0.4 * np.sin(oth)], color="0.4", ls="--")
        ax.add_patch(Circle((x, y), 0.22, color="#3b6fb6", alpha=0.8))
        ax.plot([x, x + 0.4 * np.cos(th)], [y, y + 0.4 * np.sin(th)], color="black", lw=1.5)
        ax.set_xlim(x - reach, x + reach)
        ax.set_ylim(y - reach, y + reach)
        ax.set_title(str(panel["caption"]), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("")
        ax.set_ylabel("")
        if framed:
            frame = panel.get("frame")
            axes[1, k].axis("off")
            if frame is not None:
                axes[1, k].imshow(np.asarray(frame), interpolation="nearest")
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path, 100)


@plain_text()
def sanity_figure(data: Mapping[str, object], path: str | Path) -> Path:
    """Save the controller's sanity check (``xfuzzy.explain.controller_sanity``) as grouped bars: per
    randomisation, how much of the explanation changed (sentence, leading rule, shares of the pull) and
    the chain saliency's rank correlation with the trained controller's."""
    groups = [(k, data[k]) for k in ("consequents", "cnn") if data.get(k)]
    names = ["sentence changed", "leading rule changed", "shares of the pull moved", "saliency rank corr."]
    keys = ["sentence_changed", "leading_rule_changed", "pull_distance", "saliency_rho"]
    fig, ax = plt.subplots(figsize=(6.2, 3.0))
    width = 0.8 / max(len(groups), 1)
    for g, (label, m) in enumerate(groups):
        values = [float(m.get(k, float("nan"))) if m.get(k) is not None else float("nan") for k in keys]  # type: ignore[attr-defined]
        ax.bar(np.arange(len(keys)) + g * width, np.nan_to_num(values), width, label=f"{label} randomised")
    ax.axhline(float(data.get("flag_correlation", 0.5)), color="0.4", ls="--", lw=0.8)  # type: ignore[arg-type]
    ax.set_xticks(np.arange(len(keys)) + width * (len(groups) - 1) / 2, names, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("share / distance / rho")
    ax.legend(fontsize=8)
    ax.set_title("do the explanations change with the controller?", fontsize=9)
    return _save(fig, path, 110)
