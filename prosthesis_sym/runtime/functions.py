"""Load the generated functions: compiled C through ``casadi.external``, or the serialized ones.

The generated files live in ``generated/`` at the project root (override with
the environment variable ``PROSTHESIS_SYM_GENERATED``). The C sources are
compiled once into ``build/`` (override with ``PROSTHESIS_SYM_BUILD``) as a
shared library whose name carries the source's sha256, so a stale library is
never loaded. Where no C compiler is found, the serialized ``.casadi``
functions are loaded instead, and a warning says so once.

This module never imports SymPy.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

__all__ = ["CompilerError", "GeneratedFilesMissing", "generated_dir", "build_dir", "manifest", "find_compiler",
           "build_shared_library", "load_function", "BACKENDS"]

log = logging.getLogger(__name__)

BACKENDS = ("auto", "compiled", "serialized")
PROJECT_ROOT = Path(__file__).resolve().parents[2]


class CompilerError(RuntimeError):
    """The C compiler failed; the message carries its command line and stderr."""


class GeneratedFilesMissing(RuntimeError):
    """``generated/`` lacks a file; run ``make generate``."""


def generated_dir() -> Path:
    env = os.environ.get("PROSTHESIS_SYM_GENERATED")
    return Path(env) if env else PROJECT_ROOT / "generated"


def build_dir() -> Path:
    env = os.environ.get("PROSTHESIS_SYM_BUILD")
    return Path(env) if env else PROJECT_ROOT / "build"


@functools.lru_cache(maxsize=None)
def _manifest(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise GeneratedFilesMissing(f"{path} not found: run `make generate`") from None


def manifest() -> dict:
    """The parsed ``generated/manifest.json``."""
    return _manifest(generated_dir() / "manifest.json")


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH; None if none."""
    for name in filter(None, (os.environ.get("CC"), "cc", "gcc", "clang")):
        path = shutil.which(name)
        if path:
            return path
    return None


C_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-pedantic")


def build_shared_library(source: Path, out_dir: Path | None = None, compiler: str | None = None,
                         extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile one C source into a shared library named after its content hash.

    Raises
    ------
    CompilerError
        If no compiler is found or compilation fails (with the compiler's stderr).
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise CompilerError("no C compiler found (set CC or install cc)")
    data = source.read_bytes()
    tag = hashlib.sha256(data + " ".join(extra_flags).encode()).hexdigest()[:16]
    out_dir = out_dir or build_dir()
    target = out_dir / f"lib{source.stem}-{tag}.so"
    if target.exists():
        return target
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=out_dir)
    os.close(fd)
    cmd = [compiler, *C_FLAGS, *extra_flags, "-o", tmp, str(source), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        Path(tmp).unlink(missing_ok=True)
        raise CompilerError(f"C compilation failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
    os.replace(tmp, target)
    log.info("compiled %s -> %s", source.name, target)
    return target


@functools.lru_cache(maxsize=None)
def _compiled_library(source: Path) -> Path:
    return build_shared_library(source)


@functools.lru_cache(maxsize=None)
def _warn_no_compiler() -> None:
    log.warning("no C compiler found: using the serialized CasADi functions of generated/casadi "
                "(slower than the compiled C)")


@functools.lru_cache(maxsize=None)
def load_function(name: str, backend: str = "auto") -> ca.Function:
    """A generated function by name (see ``generated/manifest.json`` for the list).

    Parameters
    ----------
    name : str
        e.g. ``"leg_ode"``, ``"damper_ode"``.
    backend : {"auto", "compiled", "serialized"}
        ``compiled``: the C library via ``casadi.external`` (built on first
        use); ``serialized``: ``casadi.Function.load`` of ``casadi/<name>.casadi``
        (an SX function, differentiable by CasADi); ``auto``: compiled where a
        compiler exists, else serialized.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    info = manifest()
    names = [f["name"] for f in info["functions"]]
    if name not in names:
        raise KeyError(f"no generated function {name!r}; generated: {', '.join(names)}")
    if backend == "auto":
        if find_compiler() is None:
            _warn_no_compiler()
            backend = "serialized"
        else:
            backend = "compiled"
    if backend == "serialized":
        path = generated_dir() / "casadi" / f"{name}.casadi"
        if not path.exists():
            raise GeneratedFilesMissing(f"{path} not found: run `make generate`")
        return ca.Function.load(str(path))
    source = generated_dir() / info["c_sources"][0]
    if not source.exists():
        raise GeneratedFilesMissing(f"{source} not found: run `make generate`")
    return ca.external(name, str(_compiled_library(source)))
