"""The figure of the rotary knee's sizing (:mod:`.actuator`), in the house style of :mod:`prosthesis_sym.figures`.

``prosthesis-sym size-knee --plot DIR`` writes ``sizing.png``: every walked candidate's brake mass against its
worst normalized target margin (:func:`.walk_margins.worst`; below 0 a target is missed), those that meet every
target filled, the reference preset and the chosen knee marked, the paper's damper (no mass estimate) as a
horizontal line at its worst margin; a margin below :data:`FLOOR` on the floor (the paper's damper's line there
names its own margin in the legend).
"""

from __future__ import annotations

from pathlib import Path

from ..figures import new_figure, save_figure, styled
from .actuator import Candidate, Sizing

__all__ = ["FIGURE_FILES", "FLOOR", "sizing_figure", "write_sizing"]

FIGURE_FILES = ("sizing.png",)
"""The files :func:`write_sizing` writes (their suffix that of the format)."""

FLOOR = -20.0
"""The lowest worst margin [-] drawn where it is: a knee below it (a fall counts -10 a walk) is drawn on it as a
downward triangle, so that one fallen knee does not flatten the others."""


def _worst(c: Candidate) -> float:
    pair = c.worst
    assert pair is not None, "only walked candidates are drawn"
    return max(pair[0], FLOOR)


@styled
def sizing_figure(sizing: Sizing):
    """Mass [kg] against the worst normalized target margin [-] of each walked candidate."""
    fig, ax = new_figure(aspect=0.85)
    walked = [c for c in sizing.candidates if c.walks is not None and c.mass is not None]
    meets = [c for c in walked if c.meets]
    misses = [c for c in walked if not c.meets]
    for group, style, label in (
        (misses, dict(marker="o", facecolors="none", edgecolors="C0"), "misses a target"),
        (meets, dict(marker="o", color="C2"), "meets every target"),
    ):
        if group:
            ax.scatter([c.mass for c in group], [_worst(c) for c in group], s=14, label=label, **style)
    below = [c for c in walked if c.worst is not None and c.worst[0] < FLOOR]
    if below:
        ax.scatter(
            [c.mass for c in below], [FLOOR] * len(below), marker="v", s=24, color="C0", label=f"below {FLOOR:g}"
        )
    for c in walked:
        if c.label == "rotary preset":
            ax.scatter([c.mass], [_worst(c)], marker="s", s=40, facecolors="none", edgecolors="C3", label="preset")
    if sizing.chosen is not None:
        c = sizing.chosen
        ax.scatter([c.mass], [_worst(c)], marker="*", s=80, color="C1", label="chosen", zorder=3)
    paper = [c for c in sizing.candidates if c.label == "paper damper" and c.walks is not None]
    if paper:
        own = paper[0].worst[0] if paper[0].worst is not None else FLOOR
        label = "paper's damper" if own >= FLOOR else f"paper's damper (at {own:.1f}, on the floor)"
        ax.axhline(_worst(paper[0]), color="C7", linestyle="--", linewidth=0.8, label=label)
    ax.axhline(0.0, color="k", linewidth=0.6)
    ax.set_xlabel("brake mass [kg]")
    ax.set_ylabel("worst target margin [-]")
    ax.set_title(f"{len(walked)} knees walked, {len(meets)} meet every target")
    ax.legend(loc="best", fontsize="small")
    return fig


def write_sizing(sizing: Sizing, folder: Path, fmt: str = "png") -> list[Path]:
    """Write :data:`FIGURE_FILES` into ``folder``; the paths written."""
    return [save_figure(sizing_figure(sizing), Path(folder) / FIGURE_FILES[0], fmt)]
