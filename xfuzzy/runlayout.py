"""The names inside a run folder (``xfuzzy demo --out RUN``), known in one place.

::

    RUN/
      config.json              preset, seed and world of the run
      dataset/                 images + targets, manifest
      cnn_multitask/           CNN bundle (+ metrics.json, learning_curve.png)
      cnn_regression/          CNN bundle
      baseline/                lidar FNN: bundle/, archive.npz, checkpoint.npz, history.json, training.json
      hybrid_multitask/        hybrid controller: bundle/ (CNN + FNN), archive.npz, history.json
      hybrid_regression/       the same with the regression-only CNN
      eval/                    <controller>/<world>/ metrics + trajectory, table.json, table.md, compare_<world>.png
      generalisation/          trained in the unseen world: <label>/, s_metric.json
      report/                  index.html + assets/
      summary.json             timings, the report's path, the evaluation table

>>> run = RunLayout(Path("runs/demo"))
>>> run.cnn("multitask").as_posix(), run.stage("hybrid_multitask").bundle.as_posix()
('runs/demo/cnn_multitask', 'runs/demo/hybrid_multitask/bundle')
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

#: The CNN variants of a run, multi-task first.
CNN_KINDS: Final = ("multitask", "regression")
#: The controller stages of a run with their labels, in training order.
CONTROLLER_STAGES: Final = (
    ("baseline", "lidar FNN"),
    ("hybrid_multitask", "hybrid multitask"),
    ("hybrid_regression", "hybrid regression"),
)
#: Which stage's controller the report explains, first one present wins.
EXPLAINED_FIRST: Final = ("hybrid_multitask", "hybrid_regression", "baseline")


@dataclass(frozen=True)
class StageLayout:
    """One training stage's folder (``baseline/``, ``hybrid_<kind>/``)."""

    folder: Path

    @property
    def bundle(self) -> Path:
        return self.folder / "bundle"

    @property
    def history(self) -> Path:
        return self.folder / "history.json"

    @property
    def archive(self) -> Path:
        return self.folder / "archive.npz"

    @property
    def checkpoint(self) -> Path:
        return self.folder / "checkpoint.npz"

    @property
    def training(self) -> Path:
        return self.folder / "training.json"


@dataclass(frozen=True)
class RunLayout:
    """The paths of one run folder; nothing is read or created by building one."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.json"

    @property
    def dataset(self) -> Path:
        return self.root / "dataset"

    def cnn(self, kind: str) -> Path:
        """The CNN bundle of ``kind`` ("multitask" or "regression")."""
        if kind not in CNN_KINDS:
            raise ValueError(f"cnn kind: expected one of {CNN_KINDS}, got {kind!r}")
        return self.root / f"cnn_{kind}"

    @property
    def baseline(self) -> StageLayout:
        return StageLayout(self.root / "baseline")

    def hybrid(self, kind: str) -> StageLayout:
        """The hybrid stage trained with the CNN of ``kind``."""
        if kind not in CNN_KINDS:
            raise ValueError(f"cnn kind: expected one of {CNN_KINDS}, got {kind!r}")
        return StageLayout(self.root / f"hybrid_{kind}")

    def stage(self, name: str) -> StageLayout:
        """A controller stage by its folder name (see :data:`CONTROLLER_STAGES`)."""
        if name not in dict(CONTROLLER_STAGES):
            raise ValueError(f"stage: expected one of {[s for s, _ in CONTROLLER_STAGES]}, got {name!r}")
        return StageLayout(self.root / name)

    @property
    def eval(self) -> Path:
        return self.root / "eval"

    @property
    def eval_table(self) -> Path:
        return self.eval / "table.json"

    def comparison_figures(self) -> list[Path]:
        """The ``eval/compare_<world>.png`` figures that exist, sorted by name."""
        return sorted(self.eval.glob("compare_*.png"))

    @property
    def generalisation(self) -> Path:
        return self.root / "generalisation"

    @property
    def report(self) -> Path:
        return self.root / "report"

    @property
    def summary(self) -> Path:
        return self.root / "summary.json"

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
