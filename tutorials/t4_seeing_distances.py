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
from sim2d import Camera, load_world
from xfuzzy.explain.saliency import CNNOcclusion, CNNSmoothGrad, sky_rows_from_camera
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
