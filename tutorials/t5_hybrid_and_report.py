# %% [markdown]
# # 5. The hybrid controller and its explanation report
#
# Camera -> CNN -> eq. 9 -> the four distances -> the fuzzy rules -> steering. The rules are trained
# by MO-VBPSO **with the CNN in the loop**: at every control step the whole swarm's cameras are
# rendered and passed through the CNN as one batch. Then we evaluate in a world the CNN and the rules
# never saw, and build the explanation report, where one decision can be followed from the pixels to
# the steering.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent) if "__file__" in globals() else "tutorials")
import torch
from _common import SMALL, out_dir

from xfuzzy.pipeline import PRESETS, run_demo

out = out_dir("t5")
torch.set_num_threads(1)

# %% [markdown]
# ## Everything at once
# `run_demo` runs each stage of the method (they are also separate `xfuzzy` commands): collect,
# train both CNNs, train the lidar baseline, train the hybrid FNN starting from the baseline's rules,
# evaluate all three controllers in three worlds, explain.

# %%
summary = run_demo(out / "run", PRESETS["quick" if SMALL else "default"], seed=0)
for m in summary["evaluation"]:
    print(
        f"{m['label']:24s} {m['world']:11s} survived {m['survived']}/{m['starts']}  "
        f"along wall {m['mean']['distance_along_wall']:5.1f} m"
    )

# %% [markdown]
# ## Follow one decision
# Open `runs/tutorials/t5/run/report/index.html` in a browser. In the **decision timeline**, move the
# slider: for each step you see the camera frame, the pixels that changed the steering most when
# covered (occlusion of the whole chain), the CNN's distances next to the lidar's, every rule's
# memberships and firing strength, and the steering. A rule with a large bar is the one that decided.
#
# To ask "what if" instead of reading one recorded run, explore the hybrid live: in a terminal,
# `xfuzzy explore runs/tutorials/t5/run/hybrid_multitask/bundle`, then open the URL it prints. Drag
# the robot and the camera frame, the CNN's S1..S4 next to the lidar's, the occlusion map of the
# steering, the rules and the steering follow; play drives it from there (`docs/explore.md`).

# %%
print("report:", summary["report"])
