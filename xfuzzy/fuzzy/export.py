"""Text forms of one TSK controller: FuzzyLite language (.fll, read and write) and MATLAB .fis (write).

Both writers are lossless: every number is written with ``repr`` (the shortest text that reads back
as the same float64). The engine they describe is the TSK of ``tsk`` (eqs. 2-4):

- one input variable per input, one term ``r<i>`` per rule; one output variable whose term ``r<i>``
  is a ``Constant`` holding rule i's consequent; rule i reads
  ``if S1 is r<i> and ... and S4 is r<i> then steer is r<i>``;
- conjunction ``AlgebraicProduct`` (eq. 4), activation ``General``, aggregation ``none``,
  defuzzifier ``WeightedAverage TakagiSugeno`` (eq. 3); implication is unused by a TSK output.
- FuzzyLite's Gaussian is ``exp(-(x - mean)^2 / (2 sigma^2))``, so the width s of eq. 2 is written
  as ``sigma = s / sqrt(2)`` (MATLAB's ``gaussmf`` has the same form). Each .fll term line also
  carries a comment ``# m=... s=...`` with the exact centre and width, which :func:`from_fll` uses so
  that ``from_fll(to_fll(tsk)) == tsk`` bit for bit (without the comment it takes
  ``s = sigma * sqrt(2)``, exact to a rounding).
- Shoulders are exported *exactly* with FuzzyLite's two-sided ``GaussianProduct`` (MATLAB
  ``gauss2mf``): mu = 1 above the centre is ``GaussianProduct m sigma inf sigma``, mu = 1 below it is
  ``GaussianProduct -inf sigma m sigma``; the left or right half is the same Gaussian as above and
  the other side is identically 1, which is the shoulder's definition.

- The input universe: a controller with ``input_range`` (``tsk``) is written with that ``range`` and
  ``lock-range: true`` on every input, so FuzzyLite clamps each input into it exactly as xfuzzy does and
  every firing strength can be recomputed from the file alone; :func:`from_fll` reads it back. Without
  one, ``lock-range`` is false and the informational range spans the rules and [0, sentinel].
- Underflow: where every rule's firing strength underflows in float64 (inputs far from every rule,
  narrow widths), FuzzyLite's weighted average is 0 / 0 (NaN) or loses precision, while xfuzzy
  evaluates eq. 3 exactly in log space (``tsk``); the exported description says so.

The comparison against pyfuzzylite's own engine lives in ``tests/xfuzzy/fuzzy/test_export.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim2d.config import SENTINEL
from xfuzzy.fuzzy.labels import rule_table
from xfuzzy.fuzzy.tsk import TSK, shoulder_masks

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
    lo, hi = float(np.min(tsk.consequents)), float(np.max(tsk.consequents))
    if lo == hi:  # a range must not be empty
        lo, hi = lo - 1.0, hi + 1.0
    return input_range, (lo, hi)


def _shoulder(tsk: TSK) -> np.ndarray:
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
    lines += [
        f"OutputVariable: {tsk.output_name}",
        "  enabled: true",
        f"  range: {_num(out_lo)} {_num(out_hi)}",
        "  lock-range: false",
        "  aggregation: none",
        "  defuzzifier: WeightedAverage TakagiSugeno",
        "  default: nan",
        "  lock-previous: false",
    ]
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
    return "\n".join(lines) + "\n"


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
    lines += [f"MF{i + 1}='{_term_name(i)}':'constant',[{fis_num(a)}]" for i, a in enumerate(tsk.consequents)]
    lines += ["", "[Rules]"]
    lines += [f"{' '.join([str(i + 1)] * tsk.n_inputs)}, {i + 1} (1) : 1" for i in range(tsk.n_rules)]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# Reading .fll back
# ----------------------------------------------------------------------------------------------


@dataclass
class _Term:
    kind: str
    values: list[float]
    comment: dict[str, float]
    line: int


@dataclass
class _Variable:
    name: str
    terms: dict[str, _Term] = field(default_factory=dict)
    range: tuple[float, float] | None = None
    lock_range: bool = False
    range_text: tuple[str, int] | None = None


def _parse_comment(comment: str) -> dict[str, float]:
    """Read ``m=<float> s=<float>`` from a term's comment; anything else is ignored."""
    found: dict[str, float] = {}
    for token in comment.split():
        key, sep, value = token.partition("=")
        if sep and key in ("m", "s"):
            try:
                found[key] = float(value)
            except ValueError:
                continue  # a comment is free text: a token that is no number is just not ours
    return found


def _fll_error(line: int, message: str) -> ValueError:
    return ValueError(f"FuzzyLite text, line {line}: {message}")


def _antecedent(term: _Term, var: str) -> tuple[float, float, str]:
    """Return (centre, width, shoulder) of one input term; shoulder is "", "above", "below" or "both"."""
    v = term.values
    if term.kind == "Gaussian" and len(v) in (2, 3) and v[2:] in ([], [1.0]):
        m, sigma, shoulder = v[0], v[1], ""
    elif term.kind == "GaussianProduct" and len(v) in (4, 5) and v[4:] in ([], [1.0]) and v[1] == v[3]:
        sigma = v[1]
        if v[0] == v[2] and math.isfinite(v[0]):
            m, shoulder = v[0], ""
        elif math.isfinite(v[0]) and v[2] == math.inf:
            m, shoulder = v[0], "above"
        elif v[0] == -math.inf and math.isfinite(v[2]):
            m, shoulder = v[2], "below"
        elif v[0] == -math.inf and v[2] == math.inf and "m" in term.comment:
            m, shoulder = term.comment["m"], "both"
        else:
            raise _fll_error(term.line, f"GaussianProduct {v} of {var!r} is neither a Gaussian nor a shoulder")
    else:
        raise _fll_error(
            term.line,
            f"term of {var!r} must be 'Gaussian mean sigma' or a shoulder 'GaussianProduct' with height 1; "
            f"got {term.kind} {v}",
        )
    if not (math.isfinite(m) and math.isfinite(sigma) and sigma > 0):
        raise _fll_error(term.line, f"term of {var!r} needs a finite mean and a positive finite sigma")
    s_exact = term.comment.get("s")
    if s_exact is not None and gaussian_sigma(s_exact) == sigma and term.comment.get("m", m) == m:
        return m, s_exact, shoulder  # the writer's exact width
    return m, sigma * _SQRT2, shoulder


def _input_setting(var: _Variable, key: str, value: str, line: int) -> None:
    """Read an input's ``lock-range: true|false`` and, where it is locked, its ``range: lo hi``.

    An unlocked range is informational (FuzzyLite does not use it to evaluate) and is not checked."""
    if key == "lock-range":
        if value not in ("true", "false"):
            raise _fll_error(line, f"lock-range must be true or false; got {value!r}")
        var.lock_range = value == "true"
    else:
        var.range_text = (value, line)
    if var.lock_range and var.range_text is not None:
        text, where = var.range_text
        try:
            lo, hi = (float(p) for p in text.split())
        except ValueError:
            raise _fll_error(where, f"range must be two numbers 'lo hi'; got {text!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise _fll_error(where, f"a locked range must be finite with lo < hi; got {text!r}")
        var.range = (lo, hi)


def _parse_rule(text: str, line: int) -> tuple[dict[str, str], str, str]:
    """Parse ``if A is t and B is t ... then Y is t [with 1.0]`` into ({input: term}, output, term)."""
    tokens = text.split()
    if tokens[-2:-1] == ["with"]:
        if float(tokens[-1]) != 1.0:
            raise _fll_error(line, "rule weights other than 1.0 are not part of the TSK")
        tokens = tokens[:-2]
    if len(tokens) < 8 or tokens[0] != "if" or "then" not in tokens:
        raise _fll_error(line, f"expected 'if X is t and ... then Y is t'; got {text!r}")
    k = tokens.index("then")
    head, tail = tokens[1:k], tokens[k + 1 :]
    conditions: dict[str, str] = {}
    for c in range(0, len(head), 4):
        part = head[c : c + 4]
        last = c + len(part) == len(head)
        ok = (len(part) == 3 and last) or (len(part) == 4 and part[3] == "and" and not last)
        if not ok or part[1] != "is" or part[0] in conditions:
            raise _fll_error(line, f"antecedent must be 'X is t' joined by 'and', each input once; got {text!r}")
        conditions[part[0]] = part[2]
    if len(tail) != 3 or tail[1] != "is":
        raise _fll_error(line, f"consequent must be 'Y is t'; got {text!r}")
    return conditions, tail[0], tail[2]


@dataclass
class _Parsed:
    """What :func:`from_fll` reads from the text before it builds the controller."""

    inputs: list[_Variable] = field(default_factory=list)
    output: _Variable | None = None
    rules: list[tuple[dict[str, str], str, str, int]] = field(default_factory=list)
    settings: dict[str, str] = field(default_factory=lambda: {"conjunction": "", "activation": "", "defuzzifier": ""})


#: Keys read and ignored (or checked elsewhere) in any section.
_IGNORED_KEYS = frozenset(
    "description enabled range lock-range default lock-previous aggregation disjunction implication".split()
)

#: What eq. 3-4 allows for each engine setting.
_EXPECTED_SETTINGS = {
    "conjunction": ("AlgebraicProduct",),
    "activation": ("General",),
    "defuzzifier": ("WeightedAverage", "WeightedAverage TakagiSugeno", "WeightedAverage Automatic"),
}


def _add_term(var: _Variable, value: str, comment: str, number: int) -> None:
    """Read ``term: name Kind parameters`` into ``var``."""
    parts = value.split()
    if len(parts) < 2:
        raise _fll_error(number, f"expected 'term: name Kind parameters'; got {value!r}")
    try:
        values = [float(p) for p in parts[2:]]
    except ValueError as exc:
        raise _fll_error(number, f"term parameters must be numbers; got {parts[2:]}") from exc
    if parts[0] in var.terms:
        raise _fll_error(number, f"term {parts[0]!r} defined twice in {var.name!r}")
    var.terms[parts[0]] = _Term(parts[1], values, _parse_comment(comment), number)


def _open_section(parsed: _Parsed, key: str, value: str, number: int) -> None:
    """A line that starts a section (``InputVariable: S1``, ``OutputVariable``, ``RuleBlock``, ``Engine``)."""
    if key == "InputVariable":
        parsed.inputs.append(_Variable(value))
    elif key == "OutputVariable":
        if parsed.output is not None:
            raise _fll_error(number, "a TSK controller has exactly one output variable")
        parsed.output = _Variable(value)
    elif key == "RuleBlock" and parsed.rules:
        raise _fll_error(number, "expected a single rule block")


def _parse_fll(text: str) -> _Parsed:
    """Read the variables, terms, rules and engine settings of FuzzyLite text, line by line."""
    parsed = _Parsed()
    section = ""
    for number, raw in enumerate(text.splitlines(), start=1):
        code, _, comment = raw.partition("#")
        code = code.strip()
        if not code:
            continue
        key, sep, value = (part.strip() for part in code.partition(":"))
        if not sep:
            raise _fll_error(number, f"expected 'key: value'; got {code!r}")
        if key in ("Engine", "InputVariable", "OutputVariable", "RuleBlock"):
            section = key
            _open_section(parsed, key, value, number)
        elif key == "term" and section in ("InputVariable", "OutputVariable"):
            var = parsed.inputs[-1] if section == "InputVariable" else parsed.output
            assert var is not None
            _add_term(var, value, comment, number)
        elif key in ("range", "lock-range") and section == "InputVariable":
            _input_setting(parsed.inputs[-1], key, value, number)
        elif key == "rule" and section == "RuleBlock":
            parsed.rules.append((*_parse_rule(value, number), number))
        elif key in parsed.settings and section in ("RuleBlock", "OutputVariable"):
            parsed.settings[key] = value
        elif key == "enabled" and value != "true":
            raise _fll_error(number, "disabled components are not part of the TSK")
        elif key == "aggregation" and value not in ("none", "UnboundedSum"):
            raise _fll_error(number, f"aggregation must be none (or UnboundedSum) for eq. 3; got {value!r}")
        elif key not in _IGNORED_KEYS:
            raise _fll_error(number, f"unexpected {key!r} in {section or 'the file'}")
    return parsed


def from_fll(text: str) -> TSK:
    """Read a controller from FuzzyLite text of the form :func:`to_fll` writes.

    Accepts one rule block of ``and``-only rules over every input, Gaussian (or shoulder
    GaussianProduct) input terms and Constant output terms, with AlgebraicProduct conjunction,
    General activation and a WeightedAverage defuzzifier; anything else raises ``ValueError`` naming
    the line.

    >>> tsk = TSK(centres=[[0.5, 2.0], [1.0, 3.0]], widths=[[1.0, 0.5], [0.3, 0.7]], consequents=[-0.3, 0.4])
    >>> from_fll(to_fll(tsk)) == tsk
    True
    """
    parsed = _parse_fll(text)
    for key, allowed in _EXPECTED_SETTINGS.items():
        if parsed.settings[key] not in allowed:
            raise ValueError(
                f"FuzzyLite text: {key} must be one of {allowed} for eq. 3-4; got {parsed.settings[key]!r}"
            )
    inputs, output, rules = parsed.inputs, parsed.output, parsed.rules
    if not inputs or output is None or not rules:
        raise ValueError("FuzzyLite text: expected input variables, one output variable and rules")
    names = [v.name for v in inputs]
    centres = np.empty((len(rules), len(inputs)))
    widths = np.empty_like(centres)
    consequents = np.empty(len(rules))
    shoulder = np.full(centres.shape, "", dtype=object)
    for i, (conditions, out_name, out_term, line) in enumerate(rules):
        if sorted(conditions) != sorted(names) or out_name != output.name:
            raise _fll_error(line, f"each rule must use every input {names} once and conclude on {output.name!r}")
        for j, var in enumerate(inputs):
            term = var.terms.get(conditions[var.name])
            if term is None:
                raise _fll_error(line, f"no term {conditions[var.name]!r} in input {var.name!r}")
            centres[i, j], widths[i, j], shoulder[i, j] = _antecedent(term, var.name)
        constant = output.terms.get(out_term)
        if constant is None or constant.kind != "Constant" or len(constant.values) != 1:
            raise _fll_error(line, f"output term {out_term!r} must be a 'Constant value' term")
        consequents[i] = constant.values[0]
    shoulders = bool((shoulder != "").any())
    locked = {v.range for v in inputs if v.lock_range}
    if locked and (len(locked) > 1 or not all(v.lock_range for v in inputs) or None in locked):
        raise ValueError("FuzzyLite text: lock-range must be true on every input or on none, with one common range")
    universe = next(iter(locked)) if locked else None
    tsk = TSK(centres, widths, consequents, tuple(names), output.name, shoulders, universe)
    if shoulders and not np.array_equal(shoulder, _shoulder(tsk)):
        raise ValueError(
            "FuzzyLite text: shoulder terms must sit, in every rule, on the input with the largest centre "
            "(above) and the one with the smallest centre (below)"
        )
    return tsk
