"""Load the generated functions: compiled C through ``casadi.external``, or the serialized ones.

The generated files are found by :func:`generated_dir`: the environment
variable ``PROSTHESIS_SYM_GENERATED``, else ``generated/`` of the project
checkout (a source tree or an editable install), else the copy an installed
package ships as ``prosthesis_sym/generated/``. The C sources are compiled
once into :func:`build_dir` (``PROSTHESIS_SYM_BUILD``, else ``build/`` of the
checkout, else a per-user cache: never into site-packages) as a shared
library whose name carries the source's sha256, so a stale library is never
loaded. Where no C compiler is found, the serialized ``.casadi``
functions are loaded instead, and a warning says so once.

This module never imports SymPy.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import json
import logging
import os
import re
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

__all__ = ["CompilerError", "GeneratedFilesMissing", "GeneratedFilesInvalid", "generated_dir", "build_dir", "in_checkout", "manifest",
           "check_manifest", "verified_file", "clear_caches", "find_compiler", "build_shared_library", "load_function", "BACKENDS",
           "c_symbol"]

log = logging.getLogger(__name__)

BACKENDS = ("auto", "compiled", "serialized")
PROJECT_ROOT = Path(__file__).resolve().parents[2]
"""The folder that holds the package: the project checkout, or site-packages for an installed package."""


class CompilerError(RuntimeError):
    """The C compiler failed; the message carries its command line and stderr."""


class GeneratedFilesMissing(RuntimeError):
    """``generated/`` lacks a file; run ``make generate``."""


class GeneratedFilesInvalid(GeneratedFilesMissing):
    """A generated file or the manifest is not what ``make generate`` wrote (edited, truncated, corrupted).

    A subclass of :class:`GeneratedFilesMissing`, so that every caller that
    handles a missing ``generated/`` (the command line: one line, exit 1)
    handles a broken one the same way.
    """


def in_checkout() -> bool:
    """Whether the package runs from the project's checkout (source tree or editable install).

    The checkout is recognized by the ``pyproject.toml`` beside the package;
    an installed package has site-packages there, which holds no
    ``pyproject.toml``.
    """
    return (PROJECT_ROOT / "pyproject.toml").is_file() and (PROJECT_ROOT / "prosthesis_sym").is_dir()


FIX = ("run `make generate`" if in_checkout() else
       "reinstall prosthesis-sym, or point PROSTHESIS_SYM_GENERATED to a folder written by "
       "`prosthesis-sym generate --out DIR`")
"""What every message about a missing or invalid generated file tells the user to do."""


def generated_dir() -> Path:
    """The folder of the generated files, ``generated/``.

    In order: the environment variable ``PROSTHESIS_SYM_GENERATED``; the
    checkout's ``generated/`` (even if missing, so that the error says to
    run ``make generate`` rather than falling back to another copy); the
    ``prosthesis_sym/generated/`` that an installed package ships
    (``pyproject.toml`` maps the committed ``generated/`` there).
    """
    env = os.environ.get("PROSTHESIS_SYM_GENERATED")
    if env:
        return Path(env)
    if in_checkout():
        return PROJECT_ROOT / "generated"
    # A regular (non-zipped) install: files() is a real folder.
    return Path(os.fspath(importlib.resources.files("prosthesis_sym") / "generated"))


def build_dir() -> Path:
    """The folder of the compiled libraries.

    ``PROSTHESIS_SYM_BUILD`` if set; the checkout's ``build/``; for an
    installed package a per-user cache, ``$XDG_CACHE_HOME/prosthesis-sym/build``
    (``~/.cache/prosthesis-sym/build`` when ``XDG_CACHE_HOME`` is unset):
    site-packages may be read-only and is shared by users and removed by
    ``pip uninstall``. The libraries carry the source's hash in their name,
    so versions never mix in the cache.
    """
    env = os.environ.get("PROSTHESIS_SYM_BUILD")
    if env:
        return Path(env)
    if in_checkout():
        return PROJECT_ROOT / "build"
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(cache) / "prosthesis-sym" / "build"


_SHA256 = re.compile(r"^[0-9a-f]{64}$")

# The manifest's schema: required key -> type. Only what the runtime relies on is required; the
# rest (versions, the controller's record, ...) is documentation for people.
_MANIFEST_KEYS: dict[str, type | tuple[type, ...]] = {
    "generator": str, "input_hash": str, "segments": int, "parameter_order": dict,
    "functions": list, "c_sources": list, "files": dict,
}


def _invalid(path: Path, why: str) -> GeneratedFilesInvalid:
    return GeneratedFilesInvalid(f"{path}: {why}; {FIX}")


def _safe_relative(name: str) -> bool:
    parts = Path(name).parts
    return bool(parts) and not Path(name).is_absolute() and ".." not in parts


def check_manifest(data: object, path: Path) -> dict:
    """``data`` (the parsed manifest at ``path``) if it has the schema the runtime relies on.

    Required: the keys of ``_MANIFEST_KEYS`` with their types; ``input_hash``
    and every value of ``files`` a lowercase sha256; ``files`` keyed by
    relative paths inside ``generated/``; every ``c_sources`` entry and the
    ``casadi/<name>.casadi`` of every function listed in ``files``.

    Raises
    ------
    GeneratedFilesInvalid
        Naming the manifest and the first violation.
    """
    if not isinstance(data, dict):
        raise _invalid(path, f"not a JSON object (got {type(data).__name__})")
    for key, kind in _MANIFEST_KEYS.items():
        if key not in data:
            raise _invalid(path, f"missing key {key!r}")
        value = data[key]
        if not isinstance(value, kind) or isinstance(value, bool):
            raise _invalid(path, f"{key!r} must be a {kind.__name__}, got {type(value).__name__}")
    if not _SHA256.match(data["input_hash"]):
        raise _invalid(path, "'input_hash' is not a sha256")
    if data["segments"] < 1:
        raise _invalid(path, f"'segments' must be at least 1, got {data['segments']}")
    files = data["files"]
    for name, sha in files.items():
        if not _safe_relative(name):
            raise _invalid(path, f"'files' names {name!r}, not a path inside generated/")
        if not isinstance(sha, str) or not _SHA256.match(sha) or sha == "0" * 64:
            raise _invalid(path, f"'files' has no valid sha256 for {name}")
    if not data["c_sources"] or not all(isinstance(c, str) for c in data["c_sources"]):
        raise _invalid(path, "'c_sources' must be a non-empty list of file names")
    for function in data["functions"]:
        if not (isinstance(function, dict) and isinstance(function.get("name"), str)
                and isinstance(function.get("inputs"), list) and isinstance(function.get("outputs"), list)):
            raise _invalid(path, "every entry of 'functions' needs a name, inputs and outputs")
    for name in (*data["c_sources"], *(f"casadi/{f['name']}.casadi" for f in data["functions"])):
        if name not in files:
            raise _invalid(path, f"'files' has no sha256 for {name}")
    return data


def _stat_key(path: Path) -> tuple[str, int, int, int]:
    """What identifies one version of a file within a process: path, inode, mtime [ns], size [bytes]."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise GeneratedFilesMissing(f"{path} not found: {FIX}") from None
    except OSError as exc:
        raise _invalid(path, f"cannot read it ({exc.strerror})") from None
    return str(path), st.st_ino, st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=64)
def _parsed_manifest(key: tuple[str, int, int, int]) -> dict:
    path = Path(key[0])
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise GeneratedFilesMissing(f"{path} not found: {FIX}") from None
    except OSError as exc:
        raise _invalid(path, f"cannot read it ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise _invalid(path, "not UTF-8 text") from None
    if not text.strip():
        raise _invalid(path, "empty")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise _invalid(path, f"not valid JSON ({exc})") from None
    return check_manifest(data, path)


def manifest() -> dict:
    """The parsed and schema-checked ``generated/manifest.json`` (re-read when the file changes).

    Raises
    ------
    GeneratedFilesMissing
        If it does not exist.
    GeneratedFilesInvalid
        If it is unreadable, empty, not JSON or not of the manifest's schema.
    """
    return _parsed_manifest(_stat_key(generated_dir() / "manifest.json"))


@functools.lru_cache(maxsize=256)
def _check_sha256(key: tuple[str, int, int, int], expected: str) -> None:
    path = Path(key[0])
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as exc:
        raise _invalid(path, f"cannot read it ({exc.strerror})") from None
    if digest != expected:
        raise _invalid(path, "its sha256 does not match generated/manifest.json (edited, truncated or "
                             "corrupted)")


def verified_file(name: str) -> Path:
    """The path of generated file ``name`` (relative, as in the manifest) after checking its sha256.

    Each version of a file (path, mtime, size) is hashed once per process,
    so the hot paths that load functions repeatedly stay fast.

    Raises
    ------
    GeneratedFilesMissing
        If the file (or the manifest) does not exist.
    GeneratedFilesInvalid
        If the manifest does not list it or its content differs from the manifest's sha256.
    """
    info = manifest()
    path = generated_dir() / name
    expected = info["files"].get(name)
    if expected is None:
        raise _invalid(generated_dir() / "manifest.json", f"lists no sha256 for {name}")
    _check_sha256(_stat_key(path), expected)
    return path


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC`` when set, else ``cc``, ``gcc`` or ``clang`` on the PATH; None if none.

    ``CC`` may carry arguments (``CC="ccache gcc"``); its first word is
    looked up on the PATH and the rest is kept. A ``CC`` that names no
    executable is an error, not a silent fallback to another compiler.

    Raises
    ------
    CompilerError
        If ``CC`` is set and its program is not found.
    """
    return _find_compiler(os.environ.get("CC", "").strip(), os.environ.get("PATH", ""))


@functools.lru_cache(maxsize=8)
def _find_compiler(env: str, search_path: str) -> str | None:
    """:func:`find_compiler` for one ``CC`` and ``PATH`` (looked up once: it runs on every function load)."""
    if env:
        try:
            words = shlex.split(env)
        except ValueError as exc:
            raise CompilerError(f"CC={env!r} cannot be split into words ({exc})") from None
        if not words:
            return _find_compiler("", search_path)
        path = shutil.which(words[0], path=search_path)
        if path is None:
            raise CompilerError(f"CC={env!r}: {words[0]} not found (fix CC or unset it)")
        return shlex.join([path, *words[1:]]) if len(words) > 1 else path
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name, path=search_path)
        if path:
            return path
    return None


C_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-pedantic")


LIBRARY_MODE = 0o755
"""Permission bits of a compiled library: loadable by every user of a shared checkout."""


def build_shared_library(source: Path, out_dir: Path | None = None, compiler: str | None = None,
                         extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile one C source into a shared library named after its content hash.

    The name carries the sha256 of the source, the compiler and the flags,
    so a stale library is never loaded; ``out_dir`` (default ``build/``) is
    created, or created again if it disappeared, and the library is written
    under a temporary name and renamed into place with mode 0755.

    Raises
    ------
    CompilerError
        If no compiler is found or compilation fails (with the compiler's stderr).
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise CompilerError("no C compiler found (set CC or install cc)")
    data = source.read_bytes()
    tag = hashlib.sha256(data + " ".join((compiler, *extra_flags)).encode()).hexdigest()[:16]
    out_dir = out_dir or build_dir()
    target = out_dir / f"lib{source.stem}-{tag}.so"
    if target.exists():
        return target
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=out_dir)
    except OSError as exc:
        raise CompilerError(f"cannot write the compiled library into {out_dir}: {exc.strerror}") from None
    os.close(fd)
    cmd = [*shlex.split(compiler), *C_FLAGS, *extra_flags, "-o", tmp, str(source), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise CompilerError(f"cannot run the C compiler {cmd[0]}: {exc.strerror}") from None
    if proc.returncode != 0:
        Path(tmp).unlink(missing_ok=True)
        raise CompilerError(f"C compilation failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
    # mkstemp creates 0600 and the linker keeps those bits (plus x): make it readable by others.
    os.chmod(tmp, LIBRARY_MODE)
    os.replace(tmp, target)
    log.info("compiled %s -> %s", source.name, target)
    return target


def _compiled_library(source: Path) -> Path:
    """The library of a verified generated source, rebuilt if ``build/`` lost it since (cheap when present)."""
    return build_shared_library(source)


@functools.lru_cache(maxsize=None)
def _warn_no_compiler() -> None:
    log.warning("no C compiler found: using the serialized CasADi functions of generated/casadi "
                "(slower than the compiled C)")


def load_function(name: str, backend: str = "auto") -> ca.Function:
    """A generated function by name (see ``generated/manifest.json`` for the list).

    The file it comes from (``casadi/<name>.casadi`` or the C source) is
    checked against the manifest's sha256 first (:func:`verified_file`).

    Parameters
    ----------
    name : str
        e.g. ``"leg_ode"``, ``"damper_ode"``.
    backend : {"auto", "compiled", "serialized"}
        ``compiled``: the C library via ``casadi.external`` (built on first
        use); ``serialized``: ``casadi.Function.load`` of ``casadi/<name>.casadi``
        (an SX function, differentiable by CasADi); ``auto``: compiled where a
        compiler exists, else serialized.

    Raises
    ------
    GeneratedFilesMissing, GeneratedFilesInvalid
        If a file is missing or differs from the manifest.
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
        path = verified_file(f"casadi/{name}.casadi")
        key = (_stat_key(path), "serialized")
    else:
        path = verified_file(info["c_sources"][0])
        key = (_stat_key(path), "compiled")
    return _load(name, key)


@functools.lru_cache(maxsize=None)
def _load(name: str, key: tuple) -> ca.Function:
    """Load one verified file once per version (``key``: its stat key and the backend)."""
    (path, *_), backend = key
    if backend == "serialized":
        try:
            return ca.Function.load(path)
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "unreadable"
            raise _invalid(Path(path), f"CasADi cannot load it ({first})") from None
    library = str(_compiled_library(Path(path)))
    info = manifest()
    function = ca.external(c_symbol(name), library)
    jacobian = f"{info.get('c_symbol_prefix', '')}jac_{name}"
    if jacobian not in info.get("c_extra_functions", ()):
        return function
    # casadi.external finds a Jacobian only as jac_<symbol>; the generated one is prefixed like every other
    # exported symbol, so it is attached here as the function's custom Jacobian (exact, for implicit integrators).
    # (CasADi wants the custom Jacobian named jac_<name>: the external one is wrapped under that name).
    return _wrapped(name, function, {"custom_jacobian": _wrapped(f"jac_{name}", ca.external(jacobian, library)),
                                     "jac_penalty": 0})


def _wrapped(name: str, function: ca.Function, options: dict | None = None) -> ca.Function:
    """``function`` as an MX function called ``name`` (with ``options``)."""
    args = [ca.MX.sym(function.name_in(i), function.sparsity_in(i)) for i in range(function.n_in())]
    return ca.Function(name, args, function.call(args), function.name_in(), function.name_out(), options or {})


def c_symbol(name: str) -> str:
    """The exported C symbol of generated function ``name`` (``psym_leg_ode``: the manifest's ``c_symbol_prefix``)."""
    return manifest().get("c_symbol_prefix", "") + name


def clear_caches() -> None:
    """Forget every loaded function and verified file (tests that swap ``generated/`` or the compiler)."""
    _load.cache_clear()
    _check_sha256.cache_clear()
    _parsed_manifest.cache_clear()


# load_function was an lru_cache; callers (tests) that reset it keep working.
load_function.cache_clear = clear_caches  # type: ignore[attr-defined]
load_function.cache_info = _load.cache_info  # type: ignore[attr-defined] # loads actually made (misses)
