"""Each decision in words, with the exact share of every rule.

A TSK's command is ``u = sum_i w_i u_i`` with ``w_i = Phi_i / sum_k Phi_k`` (eq. 3) and u_i the rule's
command (its constant a_i, or ``a_i0 + sum_j a_ij S_j`` for first-order rules), so each rule's
**contribution** ``c_i = w_i u_i`` (rad/s) is its exact part of the command: the
contributions sum to the command. Rules can pull both ways; a rule's **share of the pull** is
``|c_i| / sum_k |c_k|``, which is what the sentence gives in percent. The **strongest** rule (the
largest raw firing ``Phi_i``) is the one the ownership figures count as deciding.

:func:`decision` explains one input vector; :func:`sentence` turns it into one or two plain
sentences, for example::

    turns right at 0.62 rad/s: rule 3 (S1 Short, S2 Short, S3 Medium, S4 High: a wall ahead
    (concave corner)) gives 71% of the rules' pull (-0.44 rad/s), rule 8 (...) 22% (-0.14 rad/s);
    the other 8 rules 7%. The strongest rule, rule 3, fires at 0.84.

:func:`parse_sentence` reads the rules and percentages back (the tests check the sentence against
the numbers it was made from). :func:`why_at` drives a loaded controller to a step of a run and
explains the decision taken there (``xfuzzy why``).

``why.json`` (``xfuzzy why``) holds :func:`why_at`'s dict: ``bundle``, ``label``, ``world``, ``start``,
``step``, ``pose`` (x, y in m, heading in rad at the decision), ``sensor`` (the input source's
readings, the CNN's eq. 9 output or the lidar), ``lidar`` (the lidar's S1..S4 there),
``recorded_command`` (what the run sent, rad/s), ``check`` (|recorded - sum of the contributions|) and
``decision``: ``inputs`` (by name, as the rules read them), ``command``, ``strongest_rule`` (from 1),
``rules`` (per rule: ``rule``, ``words``, ``firing``, ``normalised``, ``consequent``, ``contribution``,
``pull``), ``named`` (rule -> whole percent, the sentence's) and ``sentence``; ``counterfactuals``: the
smallest pose change and wall move that flip the sign or change the deciding rule
(:mod:`xfuzzy.explain.counterfactual`: ``pose`` and ``wall``, each ``flip`` and ``rule``, or None).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from xfuzzy.explain.jsonable import jsonable
from xfuzzy.explain.ownership import situation
from xfuzzy.fuzzy.labels import LABEL_NAMES, rule_table
from xfuzzy.fuzzy.tsk import TSK

if TYPE_CHECKING:
    from sim2d import World
    from xfuzzy.explain.load import LoadedController

FloatArray = NDArray[np.float64]

#: Below this |command| (rad/s) the robot "goes straight".
STRAIGHT = 0.005
#: The sentence names the largest contributions until they hold this share of the pull ...
NAMED_PULL = 0.9
#: ... and at most this many rules.
MAX_NAMED = 3


def rule_words(tsk: TSK) -> list[str]:
    """Each rule's antecedents as labels and the situation its centres describe, e.g.
    ``"S1 Short, S2 Short, S3 Medium, S4 High: along the wall"``.

    Args:
        tsk: one controller.

    Returns:
        One text per rule, in rule order.
    """
    table = rule_table(tsk)
    out = []
    for i, row in enumerate(table.rows):
        labels = ", ".join(f"{a.input_name} {LABEL_NAMES[a.label]}" for a in row.antecedents)
        centres = tsk.clamp_inputs(tsk.centres[i])
        out.append(f"{labels}: {situation(centres)}")
    return out


@dataclass(frozen=True, eq=False)
class Decision:
    """One decision of a rule base, and the exact part of each rule (module doc).

    Attributes:
        inputs: (n,) the distances as the rules read them (clamped into the universe), m.
        firing: (R,) raw firing strengths Phi_i (eq. 4).
        normalised: (R,) w_i = Phi_i / sum_k Phi_k (sums to 1).
        consequents: (R,) each rule's command at these inputs, rad/s: a_i (zero order), or
            ``u_i(S) = a_i0 + sum_j a_ij S_j`` (first order).
        contributions: (R,) c_i = w_i u_i, rad/s (sums to ``command``).
        command: the steering command, rad/s, positive turns left.
        strongest: the rule with the largest raw firing (numbered from 0).
        input_names: the inputs' names.
        rules: each rule in words (:func:`rule_words`).
    """

    inputs: FloatArray
    firing: FloatArray
    normalised: FloatArray
    consequents: FloatArray
    contributions: FloatArray
    command: float
    strongest: int
    input_names: tuple[str, ...]
    rules: tuple[str, ...]

    @property
    def pull(self) -> FloatArray:
        """(R,) each rule's share of the pull, ``|c_i| / sum_k |c_k|`` (zeros where no rule pulls)."""
        total = float(np.abs(self.contributions).sum())
        return np.abs(self.contributions) / total if total > 0 else np.zeros_like(self.contributions)

    def named(self) -> list[int]:
        """The rules the sentence names (numbered from 0): the largest pulls, until :data:`NAMED_PULL`
        of it or :data:`MAX_NAMED` rules."""
        order = np.argsort(-self.pull, kind="stable")
        chosen: list[int] = []
        held = 0.0
        for i in order:
            if len(chosen) == MAX_NAMED or held >= NAMED_PULL or self.pull[i] == 0:
                break
            chosen.append(int(i))
            held += float(self.pull[i])
        return chosen

    def sentence(self) -> str:
        """The decision in words (module doc); its percentages are those of :meth:`percentages`."""
        return sentence(self)

    def percentages(self) -> dict[int, int]:
        """The named rules (numbered from 1) and their share of the pull in whole percent, as the sentence says."""
        return {i + 1: round(100 * float(self.pull[i])) for i in self.named()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data: every number the sentence was made from, and the sentence."""
        return jsonable(
            {
                "inputs": dict(zip(self.input_names, self.inputs.tolist(), strict=True)),
                "command": self.command,
                "strongest_rule": self.strongest + 1,
                "rules": [
                    {
                        "rule": i + 1,
                        "words": self.rules[i],
                        "firing": float(self.firing[i]),
                        "normalised": float(self.normalised[i]),
                        "consequent": float(self.consequents[i]),
                        "contribution": float(self.contributions[i]),
                        "pull": float(self.pull[i]),
                    }
                    for i in range(len(self.firing))
                ],
                "named": self.percentages(),
                "sentence": self.sentence(),
            }
        )


def decision(tsk: TSK, inputs: ArrayLike) -> Decision:
    """Explain the decision of ``tsk`` on one input vector.

    Args:
        tsk: one controller.
        inputs: (n,) distances, m (clamped into the controller's universe as the rules read them).

    Returns:
        The :class:`Decision`; its contributions sum to the command the controller outputs.
    """
    if tsk.is_swarm:
        raise ValueError("decision: expected one controller, got a swarm")
    x = np.asarray(inputs, dtype=np.float64)
    if x.shape != (tsk.n_inputs,):
        raise ValueError(f"inputs: expected ({tsk.n_inputs},) distances, got shape {x.shape}")
    inf = tsk.infer(x)
    w = np.asarray(inf.normalised_firing_strengths, dtype=np.float64)
    u = np.asarray(tsk.rule_outputs(x), dtype=np.float64)  # each rule's command here: a_i, or a_i0 + a_i . S
    c = w * u
    return Decision(
        inputs=np.asarray(tsk.clamp_inputs(x), dtype=np.float64),
        firing=np.asarray(inf.firing_strengths, dtype=np.float64),
        normalised=w,
        consequents=u,
        contributions=c,
        command=float(inf.output),
        strongest=int(np.argmax(np.asarray(inf.log_firing_strengths))),
        input_names=tsk.input_names,
        rules=tuple(rule_words(tsk)),
    )


def _turn(command: float) -> str:
    if abs(command) < STRAIGHT:
        return f"goes straight ({command:+.3f} rad/s)"
    return f"turns {'left' if command > 0 else 'right'} at {abs(command):.2f} rad/s"


def sentence(d: Decision) -> str:
    """The decision in one or two sentences (module doc).

    Args:
        d: the decision.

    Returns:
        The text.
    """
    named = d.named()
    shares = d.percentages()
    parts = []
    for k, i in enumerate(named):
        pull = f"{shares[i + 1]}%" + (" of the rules' pull" if k == 0 else "")
        verb = "gives " if k == 0 else ""
        against = ", against" if d.contributions[i] * d.command < 0 else ""
        parts.append(f"rule {i + 1} ({d.rules[i]}) {verb}{pull} ({d.contributions[i]:+.2f} rad/s{against})")
    rest = len(d.firing) - len(named)
    text = _turn(d.command) + ": " + (", ".join(parts) if parts else "no rule pulls")
    if rest and named:
        left = max(0, 100 - sum(shares.values()))
        text += f"; the other {rest} rules {left}%" if rest > 1 else f"; the other rule {left}%"
    text += f". The strongest rule, rule {d.strongest + 1}, fires at {d.firing[d.strongest]:.2f}."
    return text


_NAMED = re.compile(r"rule (\d+) \((?:[^()]|\([^()]*\))*\) (?:gives )?(\d+)%")


def parse_sentence(text: str) -> dict[int, int]:
    """The rules (numbered from 1) and whole percentages a :func:`sentence` names, in its order.

    >>> parse_sentence("turns left at 0.20 rad/s: rule 2 (S1 Short: along the wall) gives 80% of the "
    ...                "rules' pull (+0.16 rad/s), rule 1 (S1 High: too far (x)) 20% (+0.04 rad/s).")
    {2: 80, 1: 20}
    """
    return {int(m.group(1)): int(m.group(2)) for m in _NAMED.finditer(text)}


def why_at(loaded: LoadedController, world: World, start: int, step: int) -> dict[str, Any]:
    """Drive ``loaded`` in ``world`` from the world file's start pose ``start`` to ``step`` and explain
    the decision taken there.

    Args:
        loaded: the controller (:func:`xfuzzy.explain.load.load_controller`).
        world: the world.
        start: index of the world file's start pose, from 0.
        step: the control step, from 0.

    Returns:
        ``world``, ``start``, ``step``, ``pose`` (x, y, heading at the decision), ``sensor`` (the input
        source's readings), ``lidar`` (the lidar's S1..S4 there), ``recorded_command`` (what the
        rollout sent), ``decision`` (:meth:`Decision.to_dict`), ``check`` (|recorded - sum of the
        contributions|) and ``counterfactuals`` (:func:`xfuzzy.explain.counterfactual.counterfactuals`).

    Raises:
        ValueError: ``start`` or ``step`` out of range (an episode's steps: ``sim2d.config.EPISODE_STEPS``), or
            the run ended before ``step`` (the message says when).
    """
    from sim2d.config import EPISODE_STEPS
    from xfuzzy.control.rollout import RolloutConfig, rollout

    n = len(world.start_poses)
    if not 0 <= start < n:
        raise ValueError(f"--start {start}: '{world.name}' has start poses 0 to {n - 1}")
    if not 0 <= step < EPISODE_STEPS:
        raise ValueError(f"--step {step}: an episode has steps 0 to {EPISODE_STEPS - 1}")
    pose = world.start_poses[start]
    poses = np.array([[pose.x, pose.y, pose.theta]])
    cfg = RolloutConfig(sim=loaded.sim, max_steps=step + 1)
    res = rollout(loaded.controller, world, loaded.fresh_source(), cfg, starts=poses, record=True)
    assert res.inputs is not None and res.steer is not None and res.poses is not None
    assert res.sensor is not None and res.truth is not None
    if len(res.steer) <= step:
        how = "hit a wall" if bool(res.collision[0, 0]) else "lost the wall"
        last = len(res.steer) - 1
        raise ValueError(f"--step {step}: the run from start {start} {how} after step {last} (the last step)")
    from xfuzzy.explain.counterfactual import counterfactuals

    d = decision(loaded.controller, res.sensor[step, 0])
    recorded = float(res.steer[step, 0])
    found = counterfactuals(loaded, world, res.poses[step, 0])
    return {
        "bundle": str(loaded.folder),
        "label": loaded.label,
        "world": world.name,
        "start": start,
        "step": step,
        "pose": res.poses[step, 0].tolist(),
        "sensor": res.sensor[step, 0].tolist(),
        "lidar": res.truth[step, 0].tolist(),
        "recorded_command": recorded,
        "decision": d.to_dict(),
        "check": abs(recorded - float(d.contributions.sum())),
        "counterfactuals": found,
    }
