"""The model's contracts: names, units and order of every vector (:mod:`.layout`)."""

from .layout import Entry, Layout

__all__ = ["Entry", "Layout"]
