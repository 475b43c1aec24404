"""The model-parameter randomisation test (Adebayo et al. 2018, "Sanity checks for saliency maps").

The trained CNN's layers are re-initialised top-down and cumulatively (the heads, then the dense
layer, then the convolutions from the last to the first), with the network's own initial scheme
(Glorot-uniform weights, zero biases: :func:`xfuzzy.vision.models.init_layer`) from a seeded
generator. After each step every method's maps are computed again on the same frames and compared
with the trained network's by the Spearman rank correlation of the pixel relevances (absolute
attributions, the excluded sky rows left out), per frame and sector. A method whose maps keep a high
correlation with a fully randomised network does not depend on what the network learnt: its maps
show the image (edges, the wall), not the model.

>>> from xfuzzy.vision.models import CNNConfig, DistanceCNN
>>> [name for name, _ in cascade(DistanceCNN(CNNConfig(image_size=32, filters=4, hidden=8)))]
['heads', 'dense', 'conv4', 'conv3', 'conv2', 'conv1']
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike
from scipy.stats import rankdata

from xfuzzy.explain.attribution import DEFAULT_METHODS, explain_methods, parse_methods
from xfuzzy.explain.groundtruth import SECTORS, relevance
from xfuzzy.explain.maps import SaliencyMaps
from xfuzzy.vision.models import DistanceCNN, init_layer

#: Correlation with the fully randomised network above which a method is flagged.
FLAG_CORRELATION: float = 0.5


def cascade(model: DistanceCNN) -> list[tuple[str, list[torch.nn.Module]]]:
    """The randomisation steps, top-down: ``(name, modules re-initialised at this step)``."""
    heads: list[torch.nn.Module] = [model.regression]
    if model.classifier is not None:
        heads.append(model.classifier)
    steps: list[tuple[str, list[torch.nn.Module]]] = [("heads", heads)]
    trunk = list(model.trunk)
    dense = [m for m in trunk if isinstance(m, torch.nn.Linear)]
    convs = [m for m in trunk if isinstance(m, torch.nn.Conv2d)]
    for i, lin in enumerate(reversed(dense)):
        steps.append(("dense" if len(dense) == 1 else f"dense{len(dense) - i}", [lin]))
    for i, conv in enumerate(reversed(convs)):
        steps.append((f"conv{len(convs) - i}", [conv]))
    return steps


def spearman_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spearman rank correlation of each row pair of (M, P) arrays (average ranks for ties; NaN
    where a row is constant).

    >>> spearman_rows(np.array([[1.0, 2.0, 3.0]]), np.array([[3.0, 5.0, 9.0]])).tolist()
    [1.0]
    """
    ra = rankdata(a, axis=1)
    rb = rankdata(b, axis=1)
    ra -= ra.mean(axis=1, keepdims=True)
    rb -= rb.mean(axis=1, keepdims=True)
    den = np.sqrt((ra * ra).sum(axis=1) * (rb * rb).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray((ra * rb).sum(axis=1) / den)


def map_correlation(a: SaliencyMaps, b: SaliencyMaps, sectors: Sequence[str] = SECTORS) -> np.ndarray:
    """Spearman correlation (N, K) of two methods' relevances per frame and sector (sky rows left out)."""
    valid = ~a.excluded_rows
    cols = []
    for name in sectors:
        x = relevance(np.nan_to_num(a.attributions[:, a.output_index(name)]))[:, valid].reshape(len(a.maps), -1)
        y = relevance(np.nan_to_num(b.attributions[:, b.output_index(name)]))[:, valid].reshape(len(b.maps), -1)
        cols.append(spearman_rows(x, y))
    return np.stack(cols, axis=1)


@dataclass(frozen=True)
class RandomisationResult:
    """Spearman correlations of each method's maps with the trained network's, per step.

    ``steps``: the layer names, ``"trained"`` first (correlation 1 by definition);
    ``correlation[method][head]``: (steps, N, K) per frame and sector; ``mean``/``std`` over frames
    and sectors, (steps,).
    """

    steps: tuple[str, ...]
    correlation: dict[str, dict[str, np.ndarray]] = field(repr=False)

    def mean(self, method: str, head: str) -> np.ndarray:
        """Mean over frames and sectors per step (NaN where every map was constant)."""
        return self._reduce(method, head, np.nanmean)

    def std(self, method: str, head: str) -> np.ndarray:
        return self._reduce(method, head, np.nanstd)

    def _reduce(self, method: str, head: str, how: Any) -> np.ndarray:
        c = self.correlation[method][head].reshape(len(self.steps), -1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a step whose maps are all constant
            return np.asarray(how(c, axis=1))

    def final(self, method: str, head: str) -> float:
        """Mean correlation with the fully randomised network (every layer re-initialised)."""
        return float(self.mean(method, head)[-1])

    def flagged(self, threshold: float = FLAG_CORRELATION) -> list[tuple[str, str]]:
        """(method, head) pairs whose maps keep a correlation above ``threshold`` when fully randomised."""
        return [(m, h) for m, heads in self.correlation.items() for h in heads if self.final(m, h) > threshold]

    def to_dict(self) -> dict[str, Any]:
        return {
            "steps": list(self.steps),
            "flag_threshold": FLAG_CORRELATION,
            "methods": {
                m: {
                    h: {
                        "mean": [float(v) for v in self.mean(m, h)],
                        "std": [float(v) for v in self.std(m, h)],
                        "final": self.final(m, h),
                        "flagged": self.final(m, h) > FLAG_CORRELATION,
                    }
                    for h in heads
                }
                for m, heads in self.correlation.items()
            },
        }


def randomisation_test(
    model: DistanceCNN,
    images: Any,
    methods: str | Iterable[str] = DEFAULT_METHODS,
    *,
    sky_rows: ArrayLike | int | None = None,
    seed: int = 0,
    reference: dict[str, dict[str, SaliencyMaps]] | None = None,
) -> RandomisationResult:
    """Cascading top-down randomisation of ``model`` (a copy; the model is untouched), every method's
    maps at each step, their Spearman correlation with the trained network's maps.

    ``reference``: the trained network's maps of these images (:func:`explain_methods`), if already
    computed.
    """
    chosen = parse_methods(methods)
    if reference is None:
        reference = explain_methods(model, images, chosen, sky_rows=sky_rows, seed=seed)
    net = copy.deepcopy(model)
    gen = torch.Generator().manual_seed(seed)
    steps = ["trained"]
    per_step: list[dict[str, dict[str, np.ndarray]]] = [
        {m: {h: np.ones((len(v.maps), len(SECTORS))) for h, v in reference[m].items()} for m in chosen}
    ]
    for name, modules in cascade(net):
        for mod in modules:
            init_layer(mod, gen)  # the network's own scheme
        maps = explain_methods(net, images, chosen, sky_rows=sky_rows, seed=seed)
        per_step.append({m: {h: map_correlation(reference[m][h], maps[m][h]) for h in reference[m]} for m in chosen})
        steps.append(name)
    corr = {m: {h: np.stack([s[m][h] for s in per_step]) for h in reference[m]} for m in chosen}
    return RandomisationResult(tuple(steps), corr)
