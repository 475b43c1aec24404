"""The report's sections on decisions: control surfaces, counterfactuals and the controller's sanity check
(plain data in, the template's dicts out; figures drawn into ``tmp`` and registered in ``assets``)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from reports.figures import counterfactual_figure, sanity_figure, surface_figure


def counterfactual_block(
    decisions: Sequence[Mapping[str, Any]] | None, world: Any, assets: dict[str, Any], tmp: Path
) -> dict[str, Any] | None:
    """The counterfactuals of a few timeline decisions: a figure and the lines per decision, and
    ``counterfactuals.json`` (every record, with the world each was found in) among the assets."""
    if not decisions:
        return None
    shown, records = [], []
    for d in decisions:
        name = f"counterfactual_{int(d['step']):04d}.png"
        title = f"step {int(d['step'])}: the decision and the smallest changes of the scene that change it"
        assets[name] = counterfactual_figure(d["panels"], tmp / name, title=title)
        shown.append({"step": int(d["step"]), "file": name, "lines": list(d["lines"])})
        records.append({"step": int(d["step"]), "pose": list(d["pose"]), "world": world.to_dict(), "found": d["found"]})
    assets["counterfactuals.json"] = json.dumps(records, indent=1).encode()
    note = (
        "For a few decisions of the timeline, the smallest change of the scene, made in the simulator, that "
        "flips the turn or hands the decision to another rule: the robot shifted sideways or turned, or the "
        "wall nearest to it moved along its normal (the camera renders the changed scene and the CNN reads "
        "it, for a hybrid). The dashed ring is where the robot was; the numbers are in assets/counterfactuals.json."
    )
    return {"note": note, "decisions": shown}


def sanity_block(data: Mapping[str, Any] | None, assets: dict[str, Any], tmp: Path) -> dict[str, Any] | None:
    """The sanity check of the whole controller: its sentence, a note and the figure (None: not run)."""
    if not data:
        return None
    assets["sanity.png"] = sanity_figure(data, tmp / "sanity.png")
    note = (
        "The rule consequents are drawn again at random (the antecedents kept)"
        + (", and separately the CNN is re-initialised," if data.get("cnn") else "")
        + f" and the {data['decisions']} decisions of the timeline are explained again: an explanation that "
        "stayed the same would not be explaining this controller. Randomising the consequents keeps the "
        "firing strengths, so the strongest rule cannot change; the shares of the pull and the sentence must. "
        "The dashed line is the rank correlation above which the CNN's own randomisation test flags a map."
    )
    return {"sentence": str(data["sentence"]), "note": note, "figure": "sanity.png"}


def surfaces_block(
    surfaces: Mapping[str, Any] | None, label: str, assets: dict[str, Any], tmp: Path
) -> dict[str, Any] | None:
    """The control surfaces (``xfuzzy.explain.surface``) as figures with a note; None where there are none."""
    if not surfaces or not surfaces.get("surfaces"):
        return None
    figures = []
    for k, s in enumerate(surfaces["surfaces"]):
        name = f"surface_{k}.png"
        held = ", ".join(f"{n} = {v:.2f} m" for n, v in s["fixed"].items())
        title = f"{label}: steering over {s['x_name']} and {s['y_name']}\n{held}"
        assets[name] = surface_figure(s, tmp / name, title=title)
        caption = (
            f"steering over {s['x_name']} and {s['y_name']}, {held} (the visited states' medians); "
            f"{len(s['visited'])} visited states on top, coloured by the rule that decided them"
        )
        figures.append({"file": name, "caption": caption, "pair": f"{s['x_name']},{s['y_name']}"})
    note = (
        "The steering of the rules over a grid of the two input pairs it is most sensitive to on the visited "
        "states (mean |d steer / d S|), the other inputs held at those states' medians; the black line is "
        "where it turns neither way. The dots are the states the controller met ("
        + str(surfaces["where"])
        + "): a rule whose dots cover a region owns that situation. `xfuzzy surface` draws any pair."
    )
    return {"note": note, "figures": figures}
