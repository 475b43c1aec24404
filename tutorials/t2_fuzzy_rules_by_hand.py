# %% [markdown]
# # 2. Fuzzy rules by hand
#
# The controller is a zero-order Takagi-Sugeno (TSK) rule base. Each rule says, for example:
#
# > IF S1 is Short AND S3 is Long THEN steer = -1.5
#
# "Short" is a Gaussian membership function mu(d) = exp(-((d - m) / s)^2) with a centre m and a width
# s. A rule fires with the **product** of its memberships; the output is the firing-weighted average of
# the rules' consequents. Here we write a 3-rule wall follower by hand, watch it drive, read it as text
# and export it to FuzzyLite.

# %%
import json
import sys
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent) if "__file__" in globals() else "tutorials")
import numpy as np
from _common import out_dir, size

import sim2d
from reports.figures import surface_figure
from sim2d.plots import trajectory_figure
from xfuzzy.bundle import save_bundle
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.rollout import LidarInput
from xfuzzy.explain.load import load_controller
from xfuzzy.explain.surface import control_surface
from xfuzzy.explain.why import decision
from xfuzzy.explore.server import running
from xfuzzy.explore.state import Explorer
from xfuzzy.fuzzy.export import to_fll
from xfuzzy.fuzzy.labels import rule_table
from xfuzzy.fuzzy.tsk import TSK

out = out_dir("t2")

# %% [markdown]
# ## Memberships, firing, weighted average, by hand
# One input, two rules: "d is Near (centre 0.5) -> turn right (-1)" and "d is Far (centre 1.5) -> turn
# left (+1)". At d = 1.0 both fire equally and the output is 0.


# %%
def mu(d, m, s):
    return np.exp(-(((d - m) / s) ** 2))


d = 1.0
phi = np.array([mu(d, 0.5, 0.5), mu(d, 1.5, 0.5)])  # firing strengths (eq. 4 with one input)
y = (phi * np.array([-1.0, 1.0])).sum() / phi.sum()  # weighted average (eq. 3)
tsk = TSK(centres=[[0.5], [1.5]], widths=[[0.5], [0.5]], consequents=[-1.0, 1.0], input_names=("d",))
print("by hand:", y, " TSK:", float(tsk.output([d])))

# %% [markdown]
# ## A 3-rule wall follower
# Inputs S1..S4. A wide width (5 m) makes an input almost irrelevant to a rule.
#
# 1. S1 is Short (0.4): too close to the wall -> turn right;
# 2. S1 is Medium (1.6): too far -> turn left;
# 3. S3 is Short (0.6): a wall ahead on the left -> turn right hard.

# %%
centres = np.array([[0.4, 1.0, 1.5, 3.0], [1.6, 1.0, 1.5, 3.0], [0.8, 0.9, 0.6, 3.0]])
widths = np.array([[0.5, 5.0, 5.0, 5.0], [0.6, 5.0, 5.0, 5.0], [5.0, 5.0, 0.5, 5.0]])
hand = TSK(centres=centres, widths=widths, consequents=np.array([-1.2, 1.2, -2.5]))
inf = hand.infer(np.array([[0.8, 0.9, 2.0, 10.0]]))
print("memberships (rules x inputs):\n", np.round(inf.membership_degrees[0], 3))
print("normalised firing:", np.round(inf.normalised_firing_strengths[0], 3), "steer:", float(inf.output[0]))

# %% [markdown]
# ## Watch it drive
# `evaluate` drives a controller from every start pose and measures survival, wall distance and laps.

# %%
world = sim2d.load_world("train")
metrics, run = evaluate(hand, world, LidarInput(), EvalConfig(max_steps=size(200, 2000)))
print(f"survived {metrics['survived']}/{metrics['starts']} starts, laps {metrics['mean']['laps']:+.2f}")
trajectory_figure(
    world,
    {f"start {k}": run.poses[: int(run.steps[0, k]) + 1, k] for k in range(run.steps.shape[1])},
    out / "hand_rules.png",
    title="3 hand-written rules",
)

# %% [markdown]
# ## Labels and rule text
# The rule table names each antecedent by its centre: VS < 0 <= S < 2 <= M < 4 <= H (metres).

# %%
table = rule_table(hand)
print(table.to_text())

# %% [markdown]
# ## Export to FuzzyLite
# The same rules in the FuzzyLite language; FuzzyLite's Gaussian uses sigma = s / sqrt(2). If
# pyfuzzylite is installed, it computes the same output.

# %%
fll = to_fll(hand, input_range=(0.0, 10.0))
(out / "hand.fll").write_text(fll)
print(fll.splitlines()[0:6])
try:
    import fuzzylite as fl

    engine = fl.FllImporter().from_string(fll)
    for name, v in zip(["S1", "S2", "S3", "S4"], [0.8, 0.9, 2.0, 10.0], strict=True):
        engine.input_variable(name).value = v
    engine.process()
    print("pyfuzzylite:", engine.output_variable("steer").value, " ours:", float(inf.output[0]))
except ImportError:
    print("pyfuzzylite is not installed; skipping the cross-check")

# %% [markdown]
# ## Each decision in words, and the surface it lies on
# The command is `sum_i w_i a_i`: each rule's **part** of it is its normalised firing times its
# consequent, and the parts add up to the command exactly. `decision` computes them and says them in
# a sentence; `xfuzzy why BUNDLE --world train --step T --out DIR` does the same for step T of a run.
# A **control surface** is the steering over two inputs with the others held; `xfuzzy surface BUNDLE
# --x S1 --y S3 --out DIR` draws it with the states the controller met, coloured by the rule that
# decided each. The black line is where the robot turns neither way: left of it (S1 short) rule 1
# turns right, right of it rule 2 turns left, and along the bottom (S3 short: a wall ahead) rule 3
# turns right hard. The dots show that on its runs the robot lives near that line.

# %%
d = decision(hand, [0.8, 0.9, 2.0, 10.0])
print(d.sentence())
print("parts:", np.round(d.contributions, 3), "sum:", round(float(d.contributions.sum()), 6), "command:", d.command)
visited = np.concatenate([run.inputs[: int(run.steps[0, k]), k] for k in range(run.steps.shape[1])])
surface = control_surface(hand, "S1", "S3", "visited", visited=visited, span=(0.0, 3.0))  # the lidar's range
surface_figure(surface.to_dict(), out / "surface_s1_s3.png", title="3 hand-written rules: steering over S1 and S3")
print("held at the visited medians:", {k: round(v, 2) for k, v in surface.fixed.items()})

# %% [markdown]
# **Exercise.** Change rule 3's consequent from -2.5 to -0.5 and run the two cells again. Which
# region of the surface changes? Does the sentence at S3 = 0.6 m still name rule 3 first?

# %% [markdown]
# ## Explore the rules live (for the classroom)
# `xfuzzy explore BUNDLE` is a local web app: drag the robot anywhere, turn it, and every panel shows
# why it steers as it does (the rules' memberships and firing, the steering's sensitivity to each
# distance and the smallest change that flips the turn); *play* drives the controller from there.
# Save the three rules as a bundle, then run in a terminal
#
#     xfuzzy explore runs/tutorials/t2/hand_bundle
#
# and open the URL it prints (`docs/explore.md` has activities for a class). Here the same server
# runs for a moment in the background and answers one question: what does the robot do at one pose?

# %%
save_bundle(hand, out / "hand_bundle", force=True)
with running(Explorer(load_controller(out / "hand_bundle"), world)) as server:  # a free port of 127.0.0.1
    with urllib.request.urlopen(server.url + "api/state?x=6.3&y=3.76&theta=1.5708", timeout=60) as res:
        state = json.load(res)
rule, flip = state["dominant"], state["flip_delta"][0]
print(f"S1..S4 = {[round(v, 2) for v in state['lidar']]}, steer = {state['steer']:+.3f} rad/s")
print(f"strongest rule: R{rule + 1} (w = {state['normalised'][rule]:.2f})")
print("S1 change that flips the turn:", "none" if flip is None else f"{flip:+.3f} m")
