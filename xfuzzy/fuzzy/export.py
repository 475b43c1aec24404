"""Text forms of one TSK controller: FuzzyLite language (.fll) and MATLAB .fis, written
(:mod:`xfuzzy.fuzzy.fll_read` reads .fll back).

Both writers are lossless: every number is written with ``repr`` (the shortest text that reads back
as the same float64). The engine they describe is the TSK of ``tsk`` (eqs. 2-4):

- one input variable per input, one term ``r<i>`` per rule; one output variable whose term ``r<i>``
  is a ``Constant`` holding rule i's consequent (first-order rules: a ``Linear`` term, the slope of
  each input in order and then the constant; MATLAB's ``linear``); rule i reads
  ``if S1 is r<i> and ... and S4 is r<i> then steer is r<i>``;
- conjunction ``AlgebraicProduct`` (eq. 4), activation ``General``, aggregation ``none``,
  defuzzifier ``WeightedAverage TakagiSugeno`` (eq. 3); implication is unused by a TSK output.
- FuzzyLite's Gaussian is ``exp(-(x - mean)^2 / (2 sigma^2))``, so the width s of eq. 2 is written
  as ``sigma = s / sqrt(2)`` (MATLAB's ``gaussmf`` has the same form). Each .fll term line also
  carries a comment ``# m=... s=...`` with the exact centre and width, which ``from_fll`` uses so
  that ``from_fll(to_fll(tsk)) == tsk`` bit for bit (without the comment it takes
  ``s = sigma * sqrt(2)``, exact to a rounding).
- Shoulders are exported *exactly* with FuzzyLite's two-sided ``GaussianProduct`` (MATLAB
  ``gauss2mf``): mu = 1 above the centre is ``GaussianProduct m sigma inf sigma``, mu = 1 below it is
  ``GaussianProduct -inf sigma m sigma``; the left or right half is the same Gaussian as above and
  the other side is identically 1, which is the shoulder's definition.

- The input universe: a controller with ``input_range`` (``tsk``) is written with that ``range`` and
  ``lock-range: true`` on every input, so FuzzyLite clamps each input into it exactly as xfuzzy does and
  every firing strength can be recomputed from the file alone; ``from_fll`` reads it back. Without
  one, ``lock-range`` is false and the informational range spans the rules and [0, sentinel].
- Underflow: where every rule's firing strength underflows in float64 (inputs far from every rule,
  narrow widths), FuzzyLite's weighted average is 0 / 0 (NaN) or loses precision, while xfuzzy
  evaluates eq. 3 exactly in log space (``tsk``); the exported description says so.

The comparison against pyfuzzylite's own engine lives in ``tests/xfuzzy/fuzzy/test_export.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim2d.config import SENTINEL
from xfuzzy.fuzzy.kernels import shoulder_masks
from xfuzzy.fuzzy.labels import rule_table
from xfuzzy.fuzzy.tsk import TSK

#: Words FuzzyLite's rule parser treats as keywords or hedges: not usable as variable names.
FLL_RESERVED = frozenset(
    {"if", "is", "then", "and", "or", "with", "any", "extremely", "not", "seldom", "somewhat", "very"}
)

_SQRT2 = math.sqrt(2.0)


def gaussian_sigma(width: float) -> float:
    """Return FuzzyLite's/MATLAB's sigma for a width s of eq. 2: ``s / sqrt(2)``.

    >>> gaussian_sigma(math.sqrt(2.0))
    1.0
    """
    return float(width) / _SQRT2


def _num(x: float) -> str:
    """Shortest text that reads back as the same float64 (``inf``, ``-inf`` included)."""
    return repr(float(x))


def _term_name(rule: int) -> str:
    return f"r{rule + 1}"


def _check_exportable(tsk: TSK) -> None:
    if tsk.is_swarm:
        raise ValueError("export needs one controller; use tsk.controller(p) for a swarm member")
    for name in (*tsk.input_names, tsk.output_name):
        if name.lower() in FLL_RESERVED:
            raise ValueError(f"{name!r} is a FuzzyLite keyword and cannot name a variable; rename it")


def _ranges(tsk: TSK, input_range: tuple[float, float] | None) -> tuple[tuple[float, float], tuple[float, float]]:
    """Input and output ranges: the inputs' is the controller's universe (``tsk.input_range``) if it has
    one, else ``input_range``, else the rules' span m +- 3 s together with [0, sentinel]; the output
    spans the consequents."""
    if tsk.input_range is not None:
        if input_range is not None and tuple(map(float, input_range)) != tsk.input_range:
            raise ValueError(
                f"input_range {tuple(input_range)} differs from the controller's own universe {tsk.input_range}"
            )
        input_range = tsk.input_range
    elif input_range is None:
        input_range = (
            min(0.0, float(np.min(tsk.centres - 3 * tsk.widths))),
            max(SENTINEL, float(np.max(tsk.centres + 3 * tsk.widths))),
        )
    if tsk.first_order:  # each rule's command is linear in the inputs: its extremes lie at the box's corners
        a = tsk.consequents
        ends = np.stack([a[:, 1:] * input_range[0], a[:, 1:] * input_range[1]])  # (2, R, n)
        lo, hi = float(np.min(a[:, 0] + ends.min(0).sum(-1))), float(np.max(a[:, 0] + ends.max(0).sum(-1)))
    else:
        lo, hi = float(np.min(tsk.consequents)), float(np.max(tsk.consequents))
    if lo == hi:  # a range must not be empty
        lo, hi = lo - 1.0, hi + 1.0
    return input_range, (lo, hi)


def shoulder_kinds(tsk: TSK) -> np.ndarray:
    """Per (rule, input): "" (plain), "above", "below" or "both" (one input only): shape (R, n)."""
    out = np.full(tsk.centres.shape, "", dtype=object)
    if tsk.shoulders:
        above, below = shoulder_masks(tsk.centres)
        out[above & ~below] = "above"
        out[below & ~above] = "below"
        out[above & below] = "both"
    return out


def _input_variables(
    tsk: TSK, header: Callable[[int, str], list[str]], term: Callable[[int, float, float, float, float], str]
) -> list[str]:
    """The input variables in either syntax: per input j its ``header(j, name)`` lines, then per rule i the line
    ``term(i, m, s, left, right)``: its centre, width and the two centres of its two-sided Gaussian (FuzzyLite
    ``GaussianProduct``, MATLAB ``gauss2mf``), infinite on a shoulder's flat side (left == right: plain)."""
    flat = np.zeros(tsk.centres.shape, dtype=bool)
    above, below = shoulder_masks(tsk.centres) if tsk.shoulders else (flat, flat)
    lines: list[str] = []
    for j, var in enumerate(tsk.input_names):
        lines += header(j, var)
        for i in range(tsk.n_rules):
            m, s = float(tsk.centres[i, j]), float(tsk.widths[i, j])
            lines.append(term(i, m, s, -math.inf if below[i, j] else m, math.inf if above[i, j] else m))
    return lines


def to_fll(tsk: TSK, *, name: str = "xfuzzy_tsk", input_range: tuple[float, float] | None = None) -> str:
    """Return one controller in the FuzzyLite language (loadable by pyfuzzylite's ``FllImporter``).

    Args:
        tsk: one controller (not a swarm).
        name: the engine's name.
        input_range: the inputs' ``range`` (metres) of a controller without a universe of its own
            (informational, ``lock-range: false``); default the rules' span m +- 3 s with [0, sentinel].
            A controller with ``input_range`` is written with its universe and ``lock-range: true``.

    >>> tsk = TSK(centres=[[0.5, 2.0]], widths=[[1.0, 0.5]], consequents=[-0.3])
    >>> print(to_fll(tsk).splitlines()[6])
      term: r1 Gaussian 0.5 0.7071067811865475  # m=0.5 s=1.0
    """
    _check_exportable(tsk)
    (in_lo, in_hi), (out_lo, out_hi) = _ranges(tsk, input_range)
    lines = [
        f"Engine: {name}",
        "  description: zero-order Takagi-Sugeno controller written by xfuzzy; "
        f"mu = exp(-((x - m) / s)^2) as Gaussian m sigma with sigma = s / sqrt(2); shoulders={tsk.shoulders}; "
        + (
            "inputs are clamped to their range (lock-range) before the rules read them; "
            if tsk.input_range is not None
            else "inputs are not clamped; "
        )
        + "where every firing strength underflows in float64 FuzzyLite may return nan or lose precision, "
        "xfuzzy evaluates eq. 3 exactly in log space",
    ]
    lock = "true" if tsk.input_range is not None else "false"

    def term(i: int, m: float, s: float, left: float, right: float) -> str:
        sigma = _num(gaussian_sigma(s))
        plain = f"Gaussian {_num(m)} {sigma}"
        params = plain if left == right else f"GaussianProduct {_num(left)} {sigma} {_num(right)} {sigma}"
        return f"  term: {_term_name(i)} {params}  # m={_num(m)} s={_num(s)}"

    range_text = f"  range: {_num(in_lo)} {_num(in_hi)}"
    lines += _input_variables(
        tsk, lambda j, var: [f"InputVariable: {var}", "  enabled: true", range_text, f"  lock-range: {lock}"], term
    )
    return "\n".join([*lines, *_fll_output_and_rules(tsk, out_lo, out_hi)]) + "\n"


def _fll_output_and_rules(tsk: TSK, out_lo: float, out_hi: float) -> list[str]:
    """The .fll output variable (one Constant term per rule) and the rule block, each rule after its
    linguistic reading as a comment."""
    lines = [
        f"OutputVariable: {tsk.output_name}",
        "  enabled: true",
        f"  range: {_num(out_lo)} {_num(out_hi)}",
        "  lock-range: false",
        "  aggregation: none",
        "  defuzzifier: WeightedAverage TakagiSugeno",
        "  default: nan",
        "  lock-previous: false",
    ]
    if tsk.first_order:  # FuzzyLite's Linear: one coefficient per input in order, then the constant
        lines += [
            f"  term: {_term_name(i)} Linear {' '.join(_num(k) for k in (*a[1:], a[0]))}"
            for i, a in enumerate(tsk.consequents)
        ]
    else:
        lines += [f"  term: {_term_name(i)} Constant {_num(a)}" for i, a in enumerate(tsk.consequents)]
    lines += [
        "RuleBlock: rules",
        "  enabled: true",
        "  conjunction: AlgebraicProduct",
        "  disjunction: none",
        "  implication: none",
        "  activation: General",
    ]
    texts = rule_table(tsk).rules_text()
    for i in range(tsk.n_rules):
        conditions = " and ".join(f"{var} is {_term_name(i)}" for var in tsk.input_names)
        lines.append(f"  # {texts[i]}")
        lines.append(f"  rule: if {conditions} then {tsk.output_name} is {_term_name(i)}")
    return lines


def to_fis(tsk: TSK, *, name: str = "xfuzzy_tsk", input_range: tuple[float, float] | None = None) -> str:
    """Return one controller as a MATLAB Fuzzy Logic Toolbox .fis file (Sugeno, version 2.0).

    Memberships are ``gaussmf [sigma m]`` with sigma = s / sqrt(2), shoulders ``gauss2mf`` with an
    infinite centre on the flat side; outputs are ``constant``; AND is ``prod``, defuzzification
    ``wtaver``.

    >>> tsk = TSK(centres=[[0.5, 2.0]], widths=[[1.0, 0.5]], consequents=[-0.3])
    >>> for line in to_fis(tsk).splitlines():
    ...     if line.startswith(("MF1", "1 ")):
    ...         print(line)
    MF1='r1':'gaussmf',[0.7071067811865475 0.5]
    MF1='r1':'gaussmf',[0.35355339059327373 2.0]
    MF1='r1':'constant',[-0.3]
    1 1, 1 (1) : 1
    """
    _check_exportable(tsk)
    (in_lo, in_hi), (out_lo, out_hi) = _ranges(tsk, input_range)

    def fis_num(x: float) -> str:
        return {math.inf: "Inf", -math.inf: "-Inf"}.get(float(x), _num(x))

    lines = [
        "[System]",
        f"Name='{name}'",
        "Type='sugeno'",
        "Version=2.0",
        f"NumInputs={tsk.n_inputs}",
        "NumOutputs=1",
        f"NumRules={tsk.n_rules}",
        "AndMethod='prod'",
        "OrMethod='probor'",
        "ImpMethod='prod'",
        "AggMethod='sum'",
        "DefuzzMethod='wtaver'",
    ]

    def mf(i: int, m: float, s: float, left: float, right: float) -> str:
        sigma = fis_num(gaussian_sigma(s))
        shape = f"'gaussmf',[{sigma} {fis_num(m)}]"
        if left != right:
            shape = f"'gauss2mf',[{sigma} {fis_num(left)} {sigma} {fis_num(right)}]"
        return f"MF{i + 1}='{_term_name(i)}':{shape}"

    range_text = f"Range=[{fis_num(in_lo)} {fis_num(in_hi)}]"
    lines += _input_variables(
        tsk, lambda j, var: ["", f"[Input{j + 1}]", f"Name='{var}'", range_text, f"NumMFs={tsk.n_rules}"], mf
    )
    lines += ["", "[Output1]", f"Name='{tsk.output_name}'", f"Range=[{fis_num(out_lo)} {fis_num(out_hi)}]"]
    lines.append(f"NumMFs={tsk.n_rules}")
    if tsk.first_order:  # MATLAB's linear output: one coefficient per input, then the constant
        lines += [
            f"MF{i + 1}='{_term_name(i)}':'linear',[{' '.join(fis_num(k) for k in (*a[1:], a[0]))}]"
            for i, a in enumerate(tsk.consequents)
        ]
    else:
        lines += [f"MF{i + 1}='{_term_name(i)}':'constant',[{fis_num(a)}]" for i, a in enumerate(tsk.consequents)]
    lines += ["", "[Rules]"]
    lines += [f"{' '.join([str(i + 1)] * tsk.n_inputs)}, {i + 1} (1) : 1" for i in range(tsk.n_rules)]
    return "\n".join(lines) + "\n"
