# %% [markdown]
# # 4. Seeing distances: the CNN and its saliency maps
#
# The hybrid controller replaces the lidar by a camera: a CNN (the paper's Table I network) looks at
# the image and outputs the four sector distances S1..S4. The multi-task version also says, per
# sector, whether a wall is in range at all; eq. 9 then outputs 10 ("out of range") or the distance.
# We collect a data set in the simulator, train the CNN, and ask it where it looks.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent) if "__file__" in globals() else "tutorials")
import torch
from _common import out_dir, size

from reports.figures import saliency_grid
from reports.vision import truth_section
from sim2d import Camera, load_world
from xfuzzy.explain.saliency import CNNOcclusion, CNNSmoothGrad, sky_rows_from_camera
from xfuzzy.explain.trust import truth_data
from xfuzzy.vision.dataset import collect_dataset, load_dataset
from xfuzzy.vision.train import describe, train_cnn

out = out_dir("t4")
torch.set_num_threads(1)

# %% [markdown]
# ## A data set from the simulator
# Robots drive with a mix of policies (following with noise, wandering, drifting away) so that every
# sector is seen in and out of range. The split into train/validation/test is by episode.

# %%
manifest = collect_dataset("train", size(600, 8000), out / "dataset", seed=0, overwrite=True)
print(manifest["counts"])
data = load_dataset(out / "dataset")

# %% [markdown]
# ## Train the multi-task CNN
# Loss of eq. 8: regression error plus alpha times the per-sector binary cross-entropy.

# %%
result = train_cnn(out / "dataset", "multitask", out / "cnn", seed=0, epochs=size(1, 8), progress=False)
print(describe(result.metrics))

# %% [markdown]
# ## Where does it look?
# Occlusion slides a black 4x4 patch over the image: for the distances the map is the squared change
# of the output, for the in-range head the probability with the patch there. SmoothGrad averages the
# gradient of the out-of-range probability over 10 noisy copies. The sky rows never change, so they
# are excluded (hatched).

# %%
net = result.model
world = load_world("train")
camera = Camera(world)
test = data.indices("test")[:3]
images = data.images[test]
sky = sky_rows_from_camera(camera)
maps = CNNOcclusion(net, sky_rows=sky).attribute_all(images, stride=4)
saliency_grid(images, maps["regression"].maps, list(maps["regression"].outputs), out / "occlusion.png", int(sky.sum()))
smooth = CNNSmoothGrad(net, sky_rows=sky).attribute(images, head="classification", seed=0)
saliency_grid(images, smooth.maps, list(smooth.outputs), out / "smoothgrad.png", int(sky.sum()))
print("map shapes:", maps["regression"].maps.shape, smooth.maps.shape, "- figures in", out)

# %% [markdown]
# What to look for: the paper found the most salient pixels on the wall's edges and the far end of the
# obstacle, with some on the floor pattern. In this world the foot of the wall (where it meets the
# floor) tells the distance most directly.

# %% [markdown]
# ## Which saliency method can you trust here?
# A saliency map is usually judged by eye. Here we can do better: we own the renderer, so for every frame
# we know which pixels show the wall that each sector's lidar beams hit (`sim2d.evidence`, pure
# geometry from the robot's pose: the wall *face*, and the *foot* band where the wall meets the floor).
# `truth_data` scores each method's map of each sector against that mask (Arras et al. 2022):
#
# - **mass**: the share of |attribution| inside the mask;
# - **rank**: the share of the |mask| most relevant pixels that lie inside it;
# - **pointing**: whether the most relevant pixel lies inside it;
#
# beside a random map and a uniform map (which scores the mask's share of the pixels: chance). It also
# runs the *randomisation test* (Adebayo et al. 2018): the network's layers are re-initialised from the
# top, and a method whose maps still look the same (Spearman rank correlation above 0.5) with a fully
# random network shows the image, not what the network learnt. Integrated Gradients joins the paper's
# two methods here; `xfuzzy explain --methods occlusion,smoothgrad,ig` puts the same table in the report.

# %%
frames = data.indices("test")[: size(4, 40)]
truth = truth_data(
    {"multitask": net},
    data.images[frames],
    data.poses[frames],
    world,
    data.camera,
    sky,
    ["occlusion", "smoothgrad", "ig"],
    randomisation_frames=size(2, 8),
)
section = truth_section(truth, int(sky.sum()), {}, out)
print(f"{truth['sectors_with_mask']} masked sectors in {truth['frames']} frames")
print(" | ".join(section["header"]))
for row in section["rows"]:
    print(" | ".join(row))
for s in section["sentences"]:
    print("-", s["text"])

# %% [markdown]
# The figure below puts each method's map of one sector under the outline of that sector's evidence
# (solid: wall face, dashed: foot band), and the curves show how each method's maps decorrelate as the
# layers are randomised (both written to the tutorial's folder). What to look for: a method worth
# trusting puts several times the random map's mass on the wall *and* loses its maps when the weights
# are random. If no method beats random by much,
# the network may read something else than the wall (`experiments/saliency_groundtruth.py` also measures
# the band around the wall's top edge, the skyline, which a network can use as a depth cue too). Train
# the CNN longer (the full mode) and see whether the numbers change.

# %%
print("figures:", out / "truth_multitask.png", out / "randomisation.png")
