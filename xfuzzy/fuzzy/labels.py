"""Linguistic labels of a TSK rule base and its rule table in the paper's Table II form.

The label scale cuts the distance axis into ``VS`` (VeryShort) < ``short_from`` <= ``S`` (Short)
< ``medium_from`` <= ``M`` (Medium) < ``high_from`` <= ``H`` (High) (metres; fields of
:class:`LabelScale`). The paper's scale (0 / 2 / 4 m, Table II) is the default for a controller
without an input universe. A controller whose inputs are clamped to a universe ``[lo, hi]`` (the
default since the inputs saturate at the lidar's 3 m range) gets the universe cut in thirds
(:meth:`LabelScale.for_universe`: 0 / 1 / 2 m for [0, 3]), since the paper's ``H`` (>= 4 m) would lie
outside every reading.

An antecedent gets the label of the interval that holds the largest share of its membership
function's mass (the integral of mu over the interval, within the universe where there is one,
shoulders included), not of its centre alone: a wide function centred at 1.9 m whose mass lies
mostly above 2 m is ``M``. :func:`label_by_mass` computes it. An antecedent prints as
``LABEL(centre, width)``; a rule prints as ``IF S1 is S(0.60, 1.20) AND ... THEN steer = -0.30``.
With shoulders (see ``tsk``), the input that keeps mu = 1 above its centre prints ``... or above``
and the one below its centre ``... or below``.

The table is plain data (:meth:`RuleTable.to_dict` gives JSON-ready dicts and lists); rendering to
text or Markdown is a convenience for the CLI and the reports.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from xfuzzy.fuzzy.kernels import shoulder_masks
from xfuzzy.fuzzy.tsk import TSK

#: Short label -> full name.
LABEL_NAMES: Final[Mapping[str, str]] = {"VS": "VeryShort", "S": "Short", "M": "Medium", "H": "High"}


@dataclass(frozen=True)
class LabelScale:
    """Where the label of a centre changes (metres): VS < short_from <= S < medium_from <= M < high_from <= H.

    >>> scale = LabelScale()
    >>> [scale.label(c) for c in (-0.1, 0.0, 1.99, 2.0, 4.0, 7.5)]
    ['VS', 'S', 'S', 'M', 'H', 'H']
    """

    short_from: float = 0.0  # m; below it a centre is VeryShort (negative distances, paper)
    medium_from: float = 2.0  # m
    high_from: float = 4.0  # m

    def __post_init__(self) -> None:
        values = (self.short_from, self.medium_from, self.high_from)
        if not all(math.isfinite(v) for v in values) or not values[0] < values[1] < values[2]:
            raise ValueError(f"LabelScale needs finite short_from < medium_from < high_from; got {values}")

    def label(self, centre: float) -> str:
        """Return the short label (VS, S, M or H) of a centre."""
        if centre < self.short_from:
            return "VS"
        if centre < self.medium_from:
            return "S"
        if centre < self.high_from:
            return "M"
        return "H"

    @classmethod
    def for_universe(cls, lo: float, hi: float) -> LabelScale:
        """The universe [lo, hi] cut in thirds: S, M, H (VS lies below the universe).

        >>> LabelScale.for_universe(0.0, 3.0)
        LabelScale(short_from=0.0, medium_from=1.0, high_from=2.0)
        """
        third = (hi - lo) / 3.0
        return cls(float(lo), float(lo + third), float(lo + 2 * third))

    def intervals(self) -> tuple[tuple[str, float, float], ...]:
        """The labels with their intervals [from, to) on the real line."""
        return (
            ("VS", -math.inf, self.short_from),
            ("S", self.short_from, self.medium_from),
            ("M", self.medium_from, self.high_from),
            ("H", self.high_from, math.inf),
        )

    def to_dict(self) -> dict[str, float]:
        """Return the bounds as a plain dict."""
        return {"short_from": self.short_from, "medium_from": self.medium_from, "high_from": self.high_from}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LabelScale:
        """Build from :meth:`to_dict`'s output."""
        return cls(float(data["short_from"]), float(data["medium_from"]), float(data["high_from"]))


def _number(x: float, decimals: int) -> str:
    """Format with fixed decimals; a value that rounds to zero prints without a minus sign."""
    text = f"{x:.{decimals}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


@dataclass(frozen=True)
class Antecedent:
    """One antecedent of a rule: input name, label, centre, width, and shoulder (None, "above", "below")."""

    input_name: str
    label: str
    centre: float  # m
    width: float  # m
    shoulder: str | None = None  # "above": mu = 1 above the centre; "below": below; "both"

    def text(self, decimals: int = 2, full_names: bool = False) -> str:
        """Return ``LABEL(centre, width)``, e.g. ``S(0.60, 1.20)``, plus the shoulder if any."""
        name = LABEL_NAMES[self.label] if full_names else self.label
        core = f"{name}({_number(self.centre, decimals)}, {_number(self.width, decimals)})"
        suffix = {None: "", "above": " or above", "below": " or below", "both": " (always 1)"}[self.shoulder]
        return core + suffix


@dataclass(frozen=True)
class RuleRow:
    """One row of Table II: rule number (from 1), its antecedents, its consequent."""

    number: int
    antecedents: tuple[Antecedent, ...]
    consequent: float  # the steering command of the rule (first order: its command at the rule's centres)
    slopes: tuple[float, ...] | None = None  # first order: rad/s per m of each input away from its centre

    def command_text(self, decimals: int = 2) -> str:
        """The consequent in words: ``-0.30``, or for a first-order rule ``-0.30 + 0.90 (S1 - 0.60) ...``
        (each input measured from the rule's centre on it; inputs with a zero slope left out)."""
        text = _number(self.consequent, decimals)
        for a, k in zip(self.antecedents, self.slopes or (), strict=False):
            if k != 0.0:
                sign = "-" if k < 0 else "+"
                text += f" {sign} {_number(abs(k), decimals)} ({a.input_name} - {_number(a.centre, decimals)})"
        return text

    def text(self, output_name: str = "steer", decimals: int = 2, full_names: bool = False) -> str:
        """Return the rule as ``IF S1 is S(0.60, 1.20) AND ... THEN steer = -0.30``."""
        conditions = " AND ".join(f"{a.input_name} is {a.text(decimals, full_names)}" for a in self.antecedents)
        return f"IF {conditions} THEN {output_name} = {self.command_text(decimals)}"


@dataclass(frozen=True)
class RuleTable:
    """The rule table of one controller (Table II): a row per rule, a column per input, the output.

    >>> tsk = TSK(centres=[[0.6, 2.1], [-0.5, 4.0]], widths=[[1.2, 0.5], [0.3, 1.0]], consequents=[-0.3, 1.9])
    >>> table = rule_table(tsk)
    >>> print(table.rows[0].text())
    IF S1 is S(0.60, 1.20) AND S2 is M(2.10, 0.50) THEN steer = -0.30
    >>> print(table.to_markdown(decimals=1))
    | Rule | S1 | S2 | steer |
    | ---: | --- | --- | ---: |
    | 1 | S(0.6, 1.2) | M(2.1, 0.5) | -0.3 |
    | 2 | VS(-0.5, 0.3) | H(4.0, 1.0) | 1.9 |
    """

    input_names: tuple[str, ...]
    output_name: str
    rows: tuple[RuleRow, ...]
    scale: LabelScale = LabelScale()
    shoulders: bool = False

    @property
    def columns(self) -> tuple[str, ...]:
        """The column headers: ``Rule``, the inputs, the output."""
        return ("Rule", *self.input_names, self.output_name)

    def cells(self, decimals: int = 2, full_names: bool = False) -> list[list[str]]:
        """Return the table as rows of strings (no header)."""
        return [
            [
                str(r.number),
                *(a.text(decimals, full_names) for a in r.antecedents),
                r.command_text(decimals),
            ]
            for r in self.rows
        ]

    def rules_text(self, decimals: int = 2, full_names: bool = False) -> list[str]:
        """Return every rule as one line of text."""
        return [r.text(self.output_name, decimals, full_names) for r in self.rows]

    def to_text(self, decimals: int = 2, full_names: bool = False) -> str:
        """Render as an aligned plain-text table."""
        body = [list(self.columns), *self.cells(decimals, full_names)]
        widths = [max(len(row[k]) for row in body) for k in range(len(self.columns))]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in body)

    def to_markdown(self, decimals: int = 2, full_names: bool = False) -> str:
        """Render as a Markdown table (numbers right-aligned)."""
        align = ["---:", *(["---"] * len(self.input_names)), "---:"]
        lines = [self.columns, align, *self.cells(decimals, full_names)]
        return "\n".join("| " + " | ".join(row) + " |" for row in lines)

    def to_dict(self) -> dict[str, Any]:
        """Return the table as JSON-ready plain data (dicts, lists, strings, numbers)."""
        return {
            "columns": list(self.columns),
            "scale": self.scale.to_dict(),
            "label_names": dict(LABEL_NAMES),
            "shoulders": self.shoulders,
            "rows": [
                {
                    "rule": r.number,
                    "antecedents": [
                        {
                            "input": a.input_name,
                            "label": a.label,
                            "centre": a.centre,
                            "width": a.width,
                            "shoulder": a.shoulder,
                        }
                        for a in r.antecedents
                    ],
                    "consequent": r.consequent,
                    "slopes": None if r.slopes is None else list(r.slopes),
                }
                for r in self.rows
            ],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RuleTable:
        """Build from :meth:`to_dict`'s output."""
        columns: Sequence[str] = data["columns"]
        rows = tuple(
            RuleRow(
                int(r["rule"]),
                tuple(
                    Antecedent(a["input"], a["label"], float(a["centre"]), float(a["width"]), a["shoulder"])
                    for a in r["antecedents"]
                ),
                float(r["consequent"]),
                None if r.get("slopes") is None else tuple(float(k) for k in r["slopes"]),
            )
            for r in data["rows"]
        )
        return cls(
            tuple(columns[1:-1]),
            columns[-1],
            rows,
            LabelScale.from_dict(data["scale"]),
            bool(data["shoulders"]),
        )


def default_scale(tsk: TSK) -> LabelScale:
    """The label scale of a controller: its universe in thirds if it has one, else the paper's."""
    return LabelScale() if tsk.input_range is None else LabelScale.for_universe(*tsk.input_range)


def label_by_mass(
    centre: float,
    width: float,
    scale: LabelScale,
    universe: tuple[float, float] | None = None,
    shoulder: str | None = None,
) -> str:
    """The label whose interval holds the largest share of the membership function's mass.

    The mass of mu = exp(-((d - m) / s)^2) on [a, b] is ``s sqrt(pi) / 2 (erf((b - m) / s) -
    erf((a - m) / s))``; a shoulder adds the flat part (mu = 1) on its side. Without a universe the
    function is integrated over m +- 4 s, except that a lower shoulder's flat side stops at 0 m (no
    distance is negative). Ties go to the label of the centre.

    A function centred at 1.8 m that stays at 1 above its centre (a shoulder) has most of its mass in
    [2, 3] within the universe [0, 3], so it is Medium, not Short:

    >>> scale = LabelScale()
    >>> label_by_mass(1.8, 0.5, scale), label_by_mass(1.8, 0.5, scale, (0.0, 3.0), "above")
    ('S', 'M')
    """
    m, s = float(centre), float(width)
    if universe is not None:
        lo, hi = universe
    else:
        lo, hi = m - 4 * s, m + 4 * s
        if shoulder in ("below", "both"):
            lo = max(lo, min(0.0, m))

    def mass(a: float, b: float) -> float:
        a, b = max(a, lo), min(b, hi)
        if a >= b:
            return 0.0
        total = 0.0
        flat_above = shoulder in ("above", "both")
        flat_below = shoulder in ("below", "both")
        ga, gb = a, b  # the Gaussian part
        if flat_above and b > m:
            total += b - max(a, m)
            gb = min(b, m)
        if flat_below and a < m:
            total += min(b, m) - a
            ga = max(a, m)
        if ga < gb:
            total += s * math.sqrt(math.pi) / 2 * (math.erf((gb - m) / s) - math.erf((ga - m) / s))
        return total

    masses = {name: mass(a, b) for name, a, b in scale.intervals()}
    own = scale.label(min(max(m, lo), hi))
    best = max(masses.values())
    if masses[own] >= best:
        return own
    return max(masses, key=lambda k: masses[k])


def rule_table(tsk: TSK, scale: LabelScale | None = None) -> RuleTable:
    """Return the rule table (Table II) of one controller; labels by mass (:func:`label_by_mass`)."""
    if tsk.is_swarm:
        raise ValueError("rule_table needs one controller; use tsk.controller(p) for a swarm member")
    scale = scale if scale is not None else default_scale(tsk)
    above, below = shoulder_masks(tsk.centres)  # (R, n)
    rows = []
    for i in range(tsk.n_rules):
        antecedents = []
        for j, name in enumerate(tsk.input_names):
            shoulder = None
            if tsk.shoulders:
                shoulder = {(True, True): "both", (True, False): "above", (False, True): "below"}.get(
                    (bool(above[i, j]), bool(below[i, j]))
                )
            m, s = float(tsk.centres[i, j]), float(tsk.widths[i, j])
            label = label_by_mass(m, s, scale, tsk.input_range, shoulder)
            antecedents.append(Antecedent(name, label, m, s, shoulder))
        if tsk.first_order:  # u_i = a_i0 + sum_j a_ij S_j = u_i(m_i) + sum_j a_ij (S_j - m_ij)
            a = tsk.consequents[i]
            at_centre = float(a[0] + a[1:] @ tsk.centres[i])
            rows.append(RuleRow(i + 1, tuple(antecedents), at_centre, tuple(float(k) for k in a[1:])))
        else:
            rows.append(RuleRow(i + 1, tuple(antecedents), float(tsk.consequents[i])))
    return RuleTable(tsk.input_names, tsk.output_name, tuple(rows), scale, tsk.shoulders)


def rules_text(tsk: TSK, scale: LabelScale | None = None, decimals: int = 2, full_names: bool = False) -> list[str]:
    """Return every rule of one controller as a line of text.

    >>> tsk = TSK(centres=[[0.6, 2.1]], widths=[[1.2, 0.5]], consequents=[-0.3])
    >>> rules_text(tsk, full_names=True)
    ['IF S1 is Short(0.60, 1.20) AND S2 is Medium(2.10, 0.50) THEN steer = -0.30']
    """
    return rule_table(tsk, scale).rules_text(decimals, full_names)


def centre_labels(centres: Any, scale: LabelScale | None = None) -> np.ndarray:
    """Return the short labels of an array of centres, same shape (a numpy array of str)."""
    scale = scale if scale is not None else LabelScale()
    c = np.asarray(centres, dtype=np.float64)
    return np.select([c < scale.short_from, c < scale.medium_from, c < scale.high_from], ["VS", "S", "M"], default="H")
