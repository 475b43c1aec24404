"""The demo's presets: the size of every stage of ``xfuzzy demo`` (:func:`xfuzzy.pipeline.run_demo` runs them).

Presets (measured on a 2-core machine; see the README):

- ``quick``: tiny everything, about 2 minutes (the tests use it);
- ``default``: small defaults (10k frames, 6 + 2 CNN epochs) in train and train_cross; the multi-task
  hybrid alone (the paper's recommended one) beside the lidar baseline; each FNN trains on past its
  planned generations, up to a cap, until a candidate survives every training and validation start
  (its time per machine: the README's results); ``--train-worlds generated:4`` trains in generated
  worlds instead (docs/experiments.md);
- ``full``: the default with the hybrid's FNN budget equal to the baseline's (24 x 24 x 1000 steps),
  12k frames, 12 + 4 CNN epochs, and the regression hybrid too;
- ``paper``: the authors' lab scale (20k images, 50 particles x 200 generations x 2000 steps).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Any

from sim2d import CameraConfig, SimConfig
from sim2d.config import CameraError
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.control.train import FNNTrainConfig
from xfuzzy.optim import PSOConfig
from xfuzzy.vision.config import KINDS as CNN_KINDS
from xfuzzy.vision.config import PRECISIONS, check_cnn_camera

#: The unseen worlds: no CNN and no evaluated controller was trained in them (Fig. 5 trains copies on in unseen_hex).
UNSEEN = ("unseen_l", "unseen_hex", "unseen_hex_green")
#: The default training worlds: the paper's (convex corners only) and one with concave corners.
TRAIN_WORLDS = ("train", "train_cross")
#: The CNN kinds the demo can train, each giving one hybrid controller (the CNN's own kinds).
KINDS = CNN_KINDS
#: A ``train_worlds`` entry that stands for N generated worlds of the run's seed
#: (:func:`xfuzzy.control.generated.training_world_names`): ``"generated:4"``.
GENERATED_TOKEN = re.compile(r"generated:(\d{1,3})")


def expand_train_worlds(spec: tuple[str, ...], seed: int) -> tuple[str, ...]:
    """The world names a ``train_worlds`` spec gives for a seed: each ``generated:N`` entry becomes the
    seed's N generated training worlds (``random_<seed>`` names, apart from the evaluation worlds).

    Args:
        spec: world names (shipped, files, ``random_<seed>``) and ``generated:N`` entries.
        seed: the run's seed.

    Returns:
        The names, in order, without repeats.

    >>> expand_train_worlds(("train", "generated:2"), 1)
    ('train', 'random_100100', 'random_100101')
    """
    from xfuzzy.control.generated import training_world_names

    names: list[str] = []
    for entry in spec:
        found = GENERATED_TOKEN.fullmatch(entry)
        for name in training_world_names(int(found.group(1)), seed) if found else [entry]:
            if name not in names:
                names.append(name)
    return tuple(names)


@dataclass(frozen=True)
class FNNStage:
    """The budget of one MO-VBPSO training run."""

    particles: int
    generations: int
    steps: int  # episode length during training
    starts: int  # the world file's start poses per particle
    verify_steps: int  # episode length of the verification of candidates
    random_starts: int = 0  # more start poses beside the walls per particle (seeded, sim2d.starts)
    validation_starts: int = 0  # start poses per world the verification alone uses (FNNTrainConfig)
    max_generations: int | None = None  # train on until a candidate is verified, up to this (None: never)
    extend_by: int = 4  # generations per extension
    verify_candidates: int = 10  # top candidates driven from every verification start (each a full episode)

    def config(self, seed: int = 0, camera: CameraConfig | None = None) -> FNNTrainConfig:
        """The training settings; ``camera``: what a hybrid's rollouts render (its CNN's camera)."""
        return FNNTrainConfig(
            validation_starts=self.validation_starts,
            max_generations=self.max_generations,
            extend_by=self.extend_by,
            verify_candidates=self.verify_candidates,
            pso=PSOConfig(n_particles=self.particles, n_generations=self.generations),
            rollout=RolloutConfig(
                sim=SimConfig(camera=camera or CameraConfig()),
                max_steps=self.steps,
                n_starts=self.starts,
                random_starts=self.random_starts,
                start_seed=seed,
            ),
            verify_steps=self.verify_steps,
        )


@dataclass(frozen=True)
class Preset:
    """Sizes of every stage of the demo."""

    name: str
    images: int  # data set frames (scripted policies, in every training world)
    cnn_epochs: int
    cnn_lr: float  # Adam learning rate of the CNNs (the paper's 1e-4 needs many more epochs than a demo has)
    baseline: FNNStage  # starts per training world
    hybrid: FNNStage  # from scratch with the CNN in the loop (the paper's method); starts per training world
    unseen: FNNStage  # the Fig. 5 experiment: train on in an unseen world from the pretrained controllers
    eval_steps: int
    explain_images: int
    occlusion_stride: int
    timeline_steps: int
    held_out_starts: int = 4  # random start poses per world in the evaluation, drawn from another seed
    hybrid_from_baseline: bool = (
        False  # seed the hybrid swarm with the baseline's rules (the paper starts from scratch)
    )
    # the CNN's data and both FNNs' training: world names and "generated:N" (the seed's N generated worlds)
    train_worlds: tuple[str, ...] = TRAIN_WORLDS
    appearance: float = 0.5  # share of data set episodes in a random look (sim2d.appearance)
    aggregate_images: int = 0  # frames collected along the baseline's trajectories (0: no aggregation)
    aggregate_share: float = 0.6  # share of those episodes the baseline drives (the rest scripted)
    aggregate_epochs: int = 3  # fine-tuning epochs of each CNN on the scripted + aggregated data
    fig5_seeds: int = 3  # optimiser seeds of the Fig. 5 runs (same starts and budget: comparable curves)
    color_augment: bool = True  # photometric colour augmentation of the CNNs' batches (xfuzzy.vision.augment)
    # the camera of every data set, and so of the CNNs and hybrids (checked by sim2d.CameraConfig itself
    # and by xfuzzy.vision.config.check_cnn_camera: square, a multiple of 16, S1..S4 in view)
    camera: CameraConfig = field(default_factory=CameraConfig)
    # the CNNs' training arithmetic, and so their bundles' inference (CNNTrainConfig.precision): fp32 on every
    # machine. "auto" (bf16 autocast where the CPU has it) trains 1.8x faster per step there, but on the
    # default's seed 0 its hybrid collided in every unseen start (0/30) where the fp32 one survived all 30
    # (docs/method.md, "CNN training runs in fp32"); --cnn-precision auto or bf16 asks for it
    cnn_precision: str = "fp32"
    kinds: tuple[str, ...] = KINDS  # the CNN kinds trained, each giving a hybrid (the default: multi-task alone)
    generated_worlds: int = 20  # generated evaluation worlds (xfuzzy.control.generated), 0: none

    def training_worlds(self, seed: int) -> tuple[str, ...]:
        """The names of the worlds a run of this seed trains in (:func:`expand_train_worlds`)."""
        return expand_train_worlds(self.train_worlds, seed)

    def __post_init__(self) -> None:
        if not self.train_worlds or not all(isinstance(w, str) and w for w in self.train_worlds):
            raise ValueError(f"train_worlds: expected world names or 'generated:N' entries, got {self.train_worlds!r}")
        for entry in self.train_worlds:
            found = GENERATED_TOKEN.fullmatch(entry)
            if entry.startswith("generated") and (found is None or not 1 <= int(found.group(1)) <= 100):
                raise ValueError(f"train_worlds: expected 'generated:N' with N from 1 to 100, got {entry!r}")
        if not self.kinds or any(k not in KINDS for k in self.kinds) or len(set(self.kinds)) != len(self.kinds):
            raise ValueError(f"kinds: expected distinct CNN kinds from {KINDS}, got {self.kinds!r}")
        g = self.generated_worlds
        if isinstance(g, bool) or not isinstance(g, int) or g < 0:
            raise ValueError(f"generated_worlds: expected a count of worlds >= 0, got {g!r}")
        if self.cnn_precision not in PRECISIONS:
            raise ValueError(f"cnn_precision: expected one of {PRECISIONS}, got {self.cnn_precision!r}")
        if not isinstance(self.camera, CameraConfig):
            raise ValueError(f"camera: expected a sim2d.CameraConfig, got {type(self.camera).__name__}")
        try:
            check_cnn_camera(self.camera)
        except CameraError as e:
            raise CameraError(f"camera.{e.field}", e.problem) from None


PRESETS = {
    "quick": Preset(
        "quick",
        images=1200,
        cnn_epochs=2,
        cnn_lr=1e-3,
        baseline=FNNStage(16, 16, 300, 1, 400, random_starts=1),
        hybrid=FNNStage(8, 3, 200, 1, 200),
        unseen=FNNStage(6, 2, 150, 1, 150),
        eval_steps=400,
        explain_images=3,
        occlusion_stride=4,
        timeline_steps=12,
        aggregate_images=400,
        aggregate_epochs=1,
        fig5_seeds=2,
        generated_worlds=2,
    ),
    "default": Preset(
        "default",
        images=10000,
        cnn_epochs=6,
        cnn_lr=1e-3,
        baseline=FNNStage(24, 24, 1000, 1, 2000, random_starts=2, validation_starts=2, max_generations=36),
        # the CNN in the loop sets the demo's time: fewer candidates verified, less often. The swarm
        # starts from the baseline's rules (hybrid_from_baseline); planned for 8 generations its
        # schedule stays near them (seed 0 verified at 14), planned for 12 it drifted off and hit the cap
        hybrid=FNNStage(
            24,
            8,
            600,
            1,
            2000,
            random_starts=1,
            validation_starts=2,
            max_generations=20,
            extend_by=6,
            verify_candidates=6,
        ),
        unseen=FNNStage(10, 4, 400, 1, 400),
        eval_steps=2000,
        explain_images=5,
        occlusion_stride=4,
        timeline_steps=50,
        aggregate_images=4000,
        aggregate_epochs=2,
        kinds=("multitask",),  # the paper's recommended hybrid; --full and --paper train the regression one too
        # train_worlds stays the shipped pair: trained in four generated worlds (--train-worlds generated:4)
        # the hybrid survived more of the held-out generated worlds but lost unseen_l and train_cross on
        # seed 2 of 3, and the baseline chattered (docs/experiments.md, "The default trained on generated worlds")
        # trained from scratch (the paper's way) at this budget, one seed in two hit the cap without a
        # verified candidate and orbited 1.3-2.5 m off the wall (docs/experiments.md, "The hybrid seeded ...")
        hybrid_from_baseline=True,
    ),
    "paper": Preset(
        "paper",
        images=20000,
        cnn_epochs=40,
        cnn_lr=1e-4,
        baseline=FNNStage(50, 200, 2000, 1, 2000, random_starts=1, validation_starts=2, max_generations=240),
        hybrid=FNNStage(50, 200, 2000, 1, 2000, random_starts=1, validation_starts=2, max_generations=240),
        unseen=FNNStage(50, 50, 2000, 1, 2000),
        eval_steps=2000,
        explain_images=5,
        occlusion_stride=1,
        timeline_steps=100,
        aggregate_images=6000,
        aggregate_epochs=10,
    ),
}

# The default with the hybrid's FNN budget equal to the baseline's and 50% more CNN epochs: on the
# default's 16 x 600-step budget, one seed of three trained a hybrid that lost 6 of 10 unseen_l starts,
# and the same CNN with this budget kept all 10 (README, "`xfuzzy demo --full`").
PRESETS["full"] = replace(
    PRESETS["default"],
    name="full",
    images=12000,
    cnn_epochs=12,
    hybrid=PRESETS["default"].baseline,
    aggregate_epochs=4,
    kinds=KINDS,
)


def preset_by_name(name: str, **overrides: Any) -> Preset:
    """A preset by name, with some fields replaced."""
    if name not in PRESETS:
        raise ValueError(f"--preset: expected one of {sorted(PRESETS)}, got {name!r}")
    return replace(PRESETS[name], **overrides) if overrides else PRESETS[name]
