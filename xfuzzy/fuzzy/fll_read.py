"""Reading FuzzyLite text (.fll) back into a TSK: the inverse of :func:`xfuzzy.fuzzy.export.to_fll`.

Only the engine ``to_fll`` writes is accepted (one rule block of ``and``-only rules over every input,
Gaussian or shoulder ``GaussianProduct`` input terms, ``Constant`` (first order: ``Linear``) output terms,
eq. 3-4's operators);
anything else is refused with a ``ValueError`` naming the line. The ``# m=... s=...`` comment of a
term gives its exact centre and width (``from_fll(to_fll(tsk)) == tsk`` bit for bit); without it the
width is ``sigma * sqrt(2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from xfuzzy.fuzzy.export import gaussian_sigma, shoulder_kinds
from xfuzzy.fuzzy.tsk import TSK

__all__ = ["from_fll"]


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
    return m, sigma * math.sqrt(2.0), shoulder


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


def _consequent(term: _Term | None, name: str, n_inputs: int, first_order: bool, line: int) -> Any:
    """A rule's consequent from its output term: a ``Constant`` value, or (first order, every term of the
    output a ``Linear`` one) the constant and one slope per input (FuzzyLite writes the constant last)."""
    if first_order:
        if term is None or term.kind != "Linear" or len(term.values) != n_inputs + 1:
            raise _fll_error(
                line,
                f"output term {name!r} must be a 'Linear' term with {n_inputs + 1} coefficients (one per input, "
                f"then the constant), as every term of a first-order output; got "
                f"{'none' if term is None else f'{term.kind} with {len(term.values)}'}",
            )
        return [term.values[-1], *term.values[:-1]]
    if term is None or term.kind != "Constant" or len(term.values) != 1:
        raise _fll_error(line, f"output term {name!r} must be a 'Constant value' term")
    return term.values[0]


def from_fll(text: str) -> TSK:
    """Read a controller from FuzzyLite text of the form :func:`to_fll` writes.

    Accepts one rule block of ``and``-only rules over every input, Gaussian (or shoulder
    GaussianProduct) input terms and Constant output terms, with AlgebraicProduct conjunction,
    General activation and a WeightedAverage defuzzifier; anything else raises ``ValueError`` naming
    the line.

    >>> from xfuzzy.fuzzy.export import to_fll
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
    first_order = any(t.kind == "Linear" for t in output.terms.values())
    consequents = np.empty((len(rules), len(inputs) + 1)) if first_order else np.empty(len(rules))
    shoulder = np.full(centres.shape, "", dtype=object)
    for i, (conditions, out_name, out_term, line) in enumerate(rules):
        if sorted(conditions) != sorted(names) or out_name != output.name:
            raise _fll_error(line, f"each rule must use every input {names} once and conclude on {output.name!r}")
        for j, var in enumerate(inputs):
            term = var.terms.get(conditions[var.name])
            if term is None:
                raise _fll_error(line, f"no term {conditions[var.name]!r} in input {var.name!r}")
            centres[i, j], widths[i, j], shoulder[i, j] = _antecedent(term, var.name)
        consequents[i] = _consequent(output.terms.get(out_term), out_term, len(inputs), first_order, line)
    shoulders = bool((shoulder != "").any())
    locked = {v.range for v in inputs if v.lock_range}
    if locked and (len(locked) > 1 or not all(v.lock_range for v in inputs) or None in locked):
        raise ValueError("FuzzyLite text: lock-range must be true on every input or on none, with one common range")
    universe = next(iter(locked)) if locked else None
    tsk = TSK(centres, widths, consequents, tuple(names), output.name, shoulders, universe)
    if shoulders and not np.array_equal(shoulder, shoulder_kinds(tsk)):
        raise ValueError(
            "FuzzyLite text: shoulder terms must sit, in every rule, on the input with the largest centre "
            "(above) and the one with the smallest centre (below)"
        )
    return tsk
