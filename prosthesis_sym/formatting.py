"""Small formatters shared by the text reports, tables, figure labels and JSON writers.

Standard library only, so every layer may use them. They differ in what they do with a value that is not there:

- :func:`number_or_na`: ``"n/a"`` for None only (a NaN prints as ``nan``, an infinity as ``inf``);
- :func:`metric_or_na`: ``"n/a"`` for None and NaN (a metric that was not measured), an infinity as ``inf``;
- :func:`table_cell`: a dash in the column's width for None, NaN and an infinity;
- :func:`rounded`: None for None, NaN and an infinity (JSON has neither).

Examples
--------
>>> number_or_na(0.123456), number_or_na(None), percent_text(0.5)
('0.1235', 'n/a', '50.0 %')
>>> metric_or_na(float("nan"), " s"), metric_or_na(0.5, " s")
('n/a', '0.5 s')
>>> table_cell(1.25, "6.2f"), table_cell(float("inf"), "6.2f")
('  1.25', '     -')
>>> rounded(float("nan")) is None, rounded(1.23456789, 3)
(True, 1.235)
>>> label_number(-0.25)
'\u22120.25'
"""

from __future__ import annotations

import math

__all__ = ["number_or_na", "metric_or_na", "table_cell", "label_number", "percent_text", "rounded"]

MATH_MINUS = "\N{MINUS SIGN}"
"""The typographic minus of figure labels (U+2212), as mathtext sets it."""


def number_or_na(value: float | None, unit: str = "", digits: int = 4) -> str:
    """``value`` to ``digits`` significant digits with ``unit`` appended, or ``"n/a"`` for None."""
    return "n/a" if value is None else f"{value:.{digits}g}{unit}"


def metric_or_na(value: float | None, unit: str = "", digits: int = 4) -> str:
    """As :func:`number_or_na`, and ``"n/a"`` for NaN too: a metric that was not measured (a step response that
    never settles has a NaN settling time [s]). An infinity stays ``inf``."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}g}{unit}"


def table_cell(value: float | None, spec: str) -> str:
    """``format(value, spec)`` for a fixed-width text table, or ``"-"`` right-aligned in the width that ``spec``
    starts with (``"8.3f"``: 8) for None, NaN and an infinity (a column that does not apply to the row)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        width = int(spec.split(".")[0]) if spec[0].isdigit() else 0
        return f"{'-':>{width}}"
    return format(value, spec)


def label_number(value: float, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits for a figure's label or title, with the typographic minus."""
    return f"{value:.{digits}g}".replace("-", MATH_MINUS)


def percent_text(fraction: float | None) -> str:
    """A fraction in [0, 1] as ``"12.3 %"``, or ``"n/a"`` for None."""
    return "n/a" if fraction is None else f"{100 * fraction:.1f} %"


def rounded(value: float | None, digits: int = 6) -> float | None:
    """``value`` rounded to ``digits`` decimals for JSON; None for None, NaN or an infinity (JSON has neither)."""
    return None if value is None or not math.isfinite(value) else round(float(value), digits)
