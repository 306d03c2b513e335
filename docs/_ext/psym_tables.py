"""Sphinx directives that render the toolkit's tables from the code at build time (never typed twice).

``{plausible-ranges}`` is :data:`prosthesis_sym.parameters.PLAUSIBLE`, one row per key, with the
parameters it bounds (the names of the model layouts whose range key it is) and their description;
``{spec-bounds}`` is :data:`prosthesis_sym.design.specs.SPEC_BOUNDS`. Both are docutils tables, so they
read the same in every theme and a key added to the dictionaries appears in the page on the next build.
"""

from __future__ import annotations

import re

from docutils import nodes
from sphinx.util.docutils import SphinxDirective


def _table(header: list[str], rows: list[list[str]], widths: list[int]) -> nodes.table:
    """A docutils table of text cells, with a header row; cells in backquotes render as literals."""

    def cell(text: str) -> nodes.entry:
        paragraph = nodes.paragraph()
        for i, part in enumerate(text.split("`")):
            if part:
                paragraph += nodes.literal(part, part) if i % 2 else nodes.Text(part)
        return nodes.entry("", paragraph)

    def row(cells: list[str]) -> nodes.row:
        node = nodes.row()
        for text in cells:
            node += cell(text)
        return node

    group = nodes.tgroup(cols=len(header))
    for width in widths:
        group += nodes.colspec(colwidth=width)
    head = nodes.thead()
    head += row(header)
    body = nodes.tbody()
    for cells in rows:
        body += row(cells)
    group += head
    group += body
    table = nodes.table()
    table += group
    return table


def plausible_rows() -> list[list[str]]:
    """``[key, parameters, range, what]`` for every key of ``PLAUSIBLE``, in its order.

    The parameters of a key are the entries of the parameter layouts (leg of three segments, damper,
    knee mount, the loaded leg) whose range key it is, by the rule ``parameters`` checks with: the indexed
    leg entries by their dataclass field (``m`` bounds m1..mN), the damper's ``beta`` as ``damper.beta``,
    the rest by name. Keys no layout entry uses (the subject's height, mass and BMI) say so.
    """
    from prosthesis_sym import parameters
    from prosthesis_sym.model import layout

    layouts = [
        layout.leg_parameters(3),
        layout.DAMPER_PARAMETERS,
        layout.KNEE_MOUNT,
        layout.walk_parameters(),
    ]
    names: dict[str, list[str]] = {}
    what: dict[str, str] = {}
    for params in layouts:
        for entry in params:
            key = parameters._range_key(params, entry)
            if key not in parameters.PLAUSIBLE:
                continue
            if entry.name not in names.setdefault(key, []):
                names[key].append(entry.name)
            what.setdefault(key, entry.description)
    # an indexed leg entry's count for N = 3 segments says whether it runs to N or to N - 1
    counts = {field: len(layout.leg_parameters(3).select(field)) for field in ("m", "l", "r", "inertia", "beta")}
    rows = []
    for key, bound in parameters.PLAUSIBLE.items():
        found = names.get(key, [])
        if len(found) > 1 and found[0].endswith("1"):
            stem = re.sub(r"\d+$", "", found[0])
            shown = f"{stem}1..{stem}N" if counts[key] == 3 else f"{stem}1..{stem}(N-1)"
            described = re.sub(r" (of )?segment 1$", " of each segment", what[key])
        elif found:
            shown, described = ", ".join(found), what[key]
        else:
            shown, described = "(not a model vector entry)", key.replace("_", " ")
        rows.append([f"`{key}`", shown, bound.text(), described])
    return rows


class PlausibleRanges(SphinxDirective):
    """The plausible range of every physical parameter, from ``parameters.PLAUSIBLE``."""

    def run(self) -> list[nodes.Node]:
        return [_table(["key", "parameters", "range", "what"], plausible_rows(), [16, 20, 22, 42])]


class SpecBounds(SphinxDirective):
    """The range of every design specification value, from ``design.specs.SPEC_BOUNDS``."""

    def run(self) -> list[nodes.Node]:
        from prosthesis_sym.design.specs import SPEC_BOUNDS

        rows = [[f"`{key}`", bound.text()] for key, bound in SPEC_BOUNDS.items()]
        return [_table(["key", "range"], rows, [40, 60])]


def setup(app):
    app.add_directive("plausible-ranges", PlausibleRanges)
    app.add_directive("spec-bounds", SpecBounds)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
