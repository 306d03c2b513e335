"""C templates shipped as package data, filled by one small renderer.

Templates are ``.c`` / ``.h`` files in a ``templates/`` folder of the layer
that owns them (``prosthesis_sym/codegen/templates``,
``prosthesis_sym/runtime/fastcall/templates``). Placeholders are
``${name}`` (:class:`string.Template`); C itself never uses ``$``, so every
other character is copied as it is. Rendering is strict: a placeholder
without a value, or a value that no placeholder uses, is an error, so a
template and its caller cannot drift apart silently.
"""

from __future__ import annotations

import string
from importlib import resources
from pathlib import Path

__all__ = ["render", "template_text", "template_files"]


def template_text(package: str, name: str) -> str:
    """The text of template ``name`` in ``<package>/templates/``."""
    return resources.files(package).joinpath("templates", name).read_text(encoding="utf-8")


def render(package: str, name: str, /, **values: object) -> str:
    """Fill template ``name`` of ``package`` with ``values`` (each converted with ``str``).

    Raises
    ------
    KeyError
        A placeholder of the template has no value.
    ValueError
        A value was given that the template does not use.
    """
    template = string.Template(template_text(package, name))
    used = {m.group("named") or m.group("braced") for m in template.pattern.finditer(template.template)} - {None}
    unused = sorted(set(values) - used)
    if unused:
        raise ValueError(f"template {name} has no placeholder for {', '.join(unused)}")
    return template.substitute({k: str(v) for k, v in values.items()})


def template_files(package: str) -> list[Path]:
    """Every template file of ``package``, sorted (for the generator's input hash)."""
    folder = Path(str(resources.files(package).joinpath("templates")))
    return sorted(p for p in folder.iterdir() if p.is_file()) if folder.is_dir() else []
