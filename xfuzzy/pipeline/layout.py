"""The names inside a run folder (``xfuzzy demo --out RUN``), known in one place.

::

    RUN/
      config.json              preset, seed and training worlds of the run
      dataset/                 images + targets, manifest (scripted policies, every training world)
      dataset_aggregated/      the same, a share of the episodes driven by the baseline
      cnn_<kind>_before_aggregation/  the CNN trained on dataset/ alone (with data aggregation)
      cnn_multitask/           CNN bundle (+ metrics.json, learning_curve.png)
      cnn_regression/          CNN bundle
      baseline/                lidar FNN: bundle/, archive.npz, checkpoint.npz, history.json, training.json
      hybrid_multitask/        hybrid controller: bundle/ (CNN + FNN), archive.npz, history.json
      hybrid_regression/       the same with the regression-only CNN
      eval/                    <controller>/<world>/ metrics + trajectory, table.json, table.md, compare_<world>.png,
                               generated.json (each controller in the generated worlds)
      generalisation/          trained in the unseen world: <controller>/seed<S>/, s_metric.json,
                               final_s_metric.json, table.md
      report/                  index.html + assets/
      summary.json             timings, the report's path, the evaluation table

>>> run = RunLayout(Path("runs/demo"))
>>> run.cnn("multitask").as_posix(), run.stage("hybrid_multitask").bundle.as_posix()
('runs/demo/cnn_multitask', 'runs/demo/hybrid_multitask/bundle')
>>> run.eval_run("hybrid FNN (multitask)", "train").as_posix()
'runs/demo/eval/hybrid_FNN_multitask/train'
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final, overload

from xfuzzy.vision.config import KINDS

#: The CNN variants of a run, multi-task first (the CNN's own kinds, :data:`xfuzzy.vision.config.KINDS`).
CNN_KINDS: Final = KINDS
#: The controller stages of a run with their labels, in training order.
CONTROLLER_STAGES: Final = (
    ("baseline", "lidar FNN"),
    ("hybrid_multitask", "hybrid multitask"),
    ("hybrid_regression", "hybrid regression"),
)
#: Which stage's controller the report explains, first one present wins.
EXPLAINED_FIRST: Final = ("hybrid_multitask", "hybrid_regression", "baseline")


class _Below:
    """A path below a layout's folder, read as an attribute (``RunLayout(root).config`` is ``root/config.json``)."""

    def __init__(self, *parts: str) -> None:
        self.parts = parts

    @overload
    def __get__(self, obj: None, owner: type) -> _Below: ...

    @overload
    def __get__(self, obj: _Folder, owner: type) -> Path: ...

    def __get__(self, obj: _Folder | None, owner: type) -> _Below | Path:
        return self if obj is None else obj.base.joinpath(*self.parts)


class _Folder:
    """A layout of the paths below one folder, ``base``."""

    @property
    def base(self) -> Path:
        raise NotImplementedError


def slug(label: str) -> str:
    """A controller's label as a folder name: ``"hybrid FNN (multitask)"`` -> ``"hybrid_FNN_multitask"``."""
    return label.replace(" ", "_").replace("(", "").replace(")", "")


def _kind(kind: str) -> str:
    if kind not in CNN_KINDS:
        raise ValueError(f"cnn kind: expected one of {CNN_KINDS}, got {kind!r}")
    return kind


@dataclass(frozen=True)
class StageLayout(_Folder):
    """One training folder (``baseline/``, ``hybrid_<kind>/``, a generalisation seed's)."""

    folder: Path

    bundle = _Below("bundle")
    simplified = _Below("simplified")  # the simplified controller (xfuzzy simplify), a bundle of the same kind
    history = _Below("history.json")
    archive = _Below("archive.npz")
    checkpoint = _Below("checkpoint.npz")
    training = _Below("training.json")

    @property
    def base(self) -> Path:
        return self.folder


@dataclass(frozen=True)
class RunLayout(_Folder):
    """The paths of one run folder; nothing is read or created by building one."""

    root: Path

    config = _Below("config.json")
    dataset = _Below("dataset")
    dataset_aggregated = _Below("dataset_aggregated")
    eval = _Below("eval")
    eval_table = _Below("eval", "table.json")
    eval_markdown = _Below("eval", "table.md")
    eval_generated = _Below("eval", "generated.json")
    generalisation = _Below("generalisation")
    generalisation_curves = _Below("generalisation", "s_metric.json")
    generalisation_finals = _Below("generalisation", "final_s_metric.json")
    generalisation_markdown = _Below("generalisation", "table.md")
    report = _Below("report")
    summary = _Below("summary.json")

    @property
    def base(self) -> Path:
        return self.root

    def cnn(self, kind: str) -> Path:
        """The CNN bundle of ``kind`` ("multitask" or "regression")."""
        return self.root / f"cnn_{_kind(kind)}"

    def cnn_before_aggregation(self, kind: str) -> Path:
        """The CNN of ``kind`` trained on ``dataset/`` alone, in a run with data aggregation."""
        return self.root / f"cnn_{_kind(kind)}_before_aggregation"

    @property
    def baseline(self) -> StageLayout:
        return StageLayout(self.root / "baseline")

    def hybrid(self, kind: str) -> StageLayout:
        """The hybrid stage trained with the CNN of ``kind``."""
        return StageLayout(self.root / f"hybrid_{_kind(kind)}")

    def stage(self, name: str) -> StageLayout:
        """A controller stage by its folder name (see :data:`CONTROLLER_STAGES`)."""
        if name not in dict(CONTROLLER_STAGES):
            raise ValueError(f"stage: expected one of {[s for s, _ in CONTROLLER_STAGES]}, got {name!r}")
        return StageLayout(self.root / name)

    def eval_run(self, label: str, world: str) -> Path:
        """One controller's evaluation in one world (metrics.json, trajectory.json, trajectory.png)."""
        return self.eval / slug(label) / world

    def comparison_figure(self, world: str) -> Path:
        """The figure of every controller's first run in ``world``."""
        return self.eval / f"compare_{world}.png"

    def comparison_figures(self) -> list[Path]:
        """The ``eval/compare_<world>.png`` figures that exist, sorted by name."""
        return sorted(self.eval.glob(self.comparison_figure("*").name))

    def generalisation_run(self, label: str, seed: int) -> StageLayout:
        """A controller's training on in the unseen world with optimiser seed ``seed`` (the paper's Fig. 5)."""
        return StageLayout(self.generalisation / slug(label) / f"seed{seed}")

    def is_run(self) -> bool:
        """Whether the folder looks like a run (a config.json, and no model.json of a bundle)."""
        return self.config.exists() and not (self.root / "model.json").exists()

    def controller_bundle(self) -> Path | None:
        """The first controller bundle that exists, in the order of :data:`EXPLAINED_FIRST`."""
        for name in EXPLAINED_FIRST:
            if (self.stage(name).bundle / "model.json").exists():
                return self.stage(name).bundle
        return None

    def cnn_bundles(self) -> dict[str, Path]:
        """The CNN bundles that exist, by kind."""
        return {kind: self.cnn(kind) for kind in CNN_KINDS if (self.cnn(kind) / "model.json").exists()}
