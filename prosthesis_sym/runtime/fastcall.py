"""Direct calls into the compiled generated functions, without CasADi's per-call conversions.

:func:`~prosthesis_sym.runtime.functions.load_function` returns a
``casadi.Function``; each call from Python converts every argument to a
``DM``, checks shapes and allocates the outputs (about 20 µs for ``leg_ode``).
This module calls the same compiled C function of the generated library
(``generated/c/prosthesis_model.c``, built by
:func:`~prosthesis_sym.runtime.functions.build_shared_library`) through
``ctypes``, with the argument, result and work vectors allocated once:

- :class:`CompiledFunction`: one call at a time. ``f(x, u, p)`` copies the
  inputs into preallocated buffers; ``f.call()`` evaluates on whatever was
  written into ``f.inputs`` (the fastest path from Python).
- :class:`BatchedFunction`: many points in one call. A small driver loops
  over the points in C, calling the generated function on each (optionally
  on several threads with OpenMP); the model is never retyped, the driver
  only moves pointers.

Only dense inputs and outputs are supported (every generated function has
them). This module never imports SymPy.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import write_atomic
from .functions import GeneratedFilesMissing, build_dir, build_shared_library, generated_dir, manifest

__all__ = ["CompiledFunction", "BatchedFunction", "StepAccumulator", "HeldRK4", "BatchOptions", "compiled_library", "default_threads"]

log = logging.getLogger(__name__)

_INT = ctypes.c_longlong  # casadi_int of the generated code ("long long int", see codegen.generate)
_copyto = np.copyto


def compiled_library() -> Path:
    """The shared library of the generated C source (compiled on first use)."""
    source = generated_dir() / manifest()["c_sources"][0]
    if not source.exists():
        raise GeneratedFilesMissing(f"{source} not found: run `make generate`")
    return build_shared_library(source)


def default_threads() -> int:
    """Cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class _Signature:
    name: str
    in_sizes: tuple[int, ...]
    out_sizes: tuple[int, ...]
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int


def _dense_sizes(lib: ctypes.CDLL, name: str, kind: str, count: int) -> tuple[int, ...]:
    sparsity = getattr(lib, f"{name}_sparsity_{kind}")
    sparsity.restype = ctypes.POINTER(_INT)
    sparsity.argtypes = [_INT]
    sizes = []
    for i in range(count):
        sp = sparsity(i)
        rows, cols = sp[0], sp[1]
        if sp[2] != 1:  # CasADi's compact marker for a dense pattern
            nnz = sp[2 + cols]
            if nnz != rows * cols:
                raise ValueError(f"{name}: {kind}put {i} is sparse; only dense arguments are supported")
        sizes.append(int(rows * cols))
    return tuple(sizes)


def _signature(lib: ctypes.CDLL, name: str) -> _Signature:
    try:
        getattr(lib, name)
    except AttributeError:
        raise KeyError(f"the compiled library has no function {name!r}") from None
    n_in, n_out = getattr(lib, f"{name}_n_in"), getattr(lib, f"{name}_n_out")
    n_in.restype = n_out.restype = _INT
    work = getattr(lib, f"{name}_work")
    sizes = [_INT() for _ in range(4)]
    if work(*(ctypes.byref(s) for s in sizes)) != 0:
        raise RuntimeError(f"{name}_work failed")
    return _Signature(name, _dense_sizes(lib, name, "in", n_in()), _dense_sizes(lib, name, "out", n_out()),
                      *(int(s.value) for s in sizes))


_TRAMPOLINE = """\
/* One-argument trampoline into a CasADi generated function (prosthesis_sym.runtime.fastcall).
 * ctypes converts each argument on every call; passing one prebuilt pointer to this context instead of
 * the five arguments of the CasADi calling convention cuts the cost of a call from Python by about half. */
typedef int (*casadi_function)(const double** arg, double** res, long long int* iw, double* w, int mem);
struct prosthesis_call {
  casadi_function fn;
  const double** arg;
  double** res;
  long long int* iw;
  double* w;
  int mem;
};
int prosthesis_call(const struct prosthesis_call* c);
int prosthesis_call(const struct prosthesis_call* c) { return c->fn(c->arg, c->res, c->iw, c->w, c->mem); }
"""


class _CallContext(ctypes.Structure):
    _fields_ = [("fn", ctypes.c_void_p), ("arg", ctypes.c_void_p), ("res", ctypes.c_void_p),
                ("iw", ctypes.c_void_p), ("w", ctypes.c_void_p), ("mem", ctypes.c_int)]


def _compile_driver(prefix: str, text: str, flags=(), depends: Path | None = None) -> Path:
    """Write a driver C source to ``build/`` under a content-hash name and compile it.

    The name carries the hash of the driver text and of ``depends`` (the
    generated source a driver includes), so a stale copy is never used; the
    source is written atomically because several processes (Dask workers)
    may build the same driver at once.
    """
    extra = depends.read_bytes() if depends is not None else b""
    tag = hashlib.sha256(extra + text.encode()).hexdigest()[:12]
    driver = build_dir() / f"{prefix}_{tag}.c"
    if not driver.exists():
        write_atomic(driver, text)
    return build_shared_library(driver, extra_flags=tuple(flags))


def _trampoline() -> ctypes.CDLL:
    return ctypes.CDLL(str(_compile_driver("prosthesis_call", _TRAMPOLINE)))


class CompiledFunction:
    """One generated function of the compiled library, called through ``ctypes``.

    Parameters
    ----------
    name : str
        A generated function, e.g. ``"leg_ode"`` or ``"damper_ode"``.
    library : path, optional
        The compiled library; default :func:`compiled_library`.

    Attributes
    ----------
    inputs : tuple of ndarray
        One preallocated buffer per input, in the function's argument order.
    outputs : tuple of ndarray
        One preallocated buffer per output; overwritten by every call.

    Notes
    -----
    A :class:`CompiledFunction` owns one work vector: it is not safe to call
    the same instance from several threads at once (make one per thread).

    Examples
    --------
    >>> from prosthesis_sym.parameters import leg_preset
    >>> f = CompiledFunction("leg_ode")
    >>> xdot = f([0.1, 0.0, 0.0, 0.0], [0.0, 0.0], leg_preset().vector())
    >>> x, u, p = f.inputs      # or: write into the buffers, then
    >>> xdot = f.call()         # evaluate without any conversion
    """

    def __init__(self, name: str, library: str | Path | None = None):
        self._lib = ctypes.CDLL(str(library or compiled_library()))
        self.signature = sig = _signature(self._lib, name)
        self.name = name
        self.inputs = tuple(np.zeros(n) for n in sig.in_sizes)
        self.outputs = tuple(np.zeros(n) for n in sig.out_sizes)
        arg = (ctypes.c_void_p * max(sig.sz_arg, 1))()
        res = (ctypes.c_void_p * max(sig.sz_res, 1))()
        for i, buf in enumerate(self.inputs):
            arg[i] = buf.ctypes.data
        for i, buf in enumerate(self.outputs):
            res[i] = buf.ctypes.data
        iw = (_INT * max(sig.sz_iw, 1))()
        w = (ctypes.c_double * max(sig.sz_w, 1))()
        checkout = getattr(self._lib, f"{name}_checkout")
        self._mem = int(checkout())
        self._release = getattr(self._lib, f"{name}_release")
        self._keep = (arg, res, iw, w)
        self._ctx = _CallContext(ctypes.cast(getattr(self._lib, name), ctypes.c_void_p).value,
                                 ctypes.addressof(arg), ctypes.addressof(res), ctypes.addressof(iw),
                                 ctypes.addressof(w), self._mem)
        self._arg = arg
        # argtypes stay unset: ctypes then passes the prebuilt context by reference without conversion.
        self._fn = _trampoline().prosthesis_call
        self._args = (ctypes.byref(self._ctx),)
        self._n_in = len(self.inputs)
        self._single = self.outputs[0] if len(self.outputs) == 1 else None

    def call(self):
        """Evaluate on the current contents of :attr:`inputs`; return the output buffer(s).

        The returned arrays are :attr:`outputs` themselves, overwritten by
        the next call: copy them to keep a value.
        """
        if self._fn(*self._args):
            raise RuntimeError(f"{self.name} returned an error")
        return self._single if self._single is not None else self.outputs

    def __call__(self, *args):
        """Copy ``args`` into the input buffers, evaluate, return the output buffer(s).

        An argument given as ``None`` keeps its buffer's current contents
        (e.g. parameters written once into ``inputs[2]``).
        """
        if len(args) != self._n_in:
            raise TypeError(f"{self.name} takes {self._n_in} arguments, got {len(args)}")
        for buf, value in zip(self.inputs, args):
            if value is not None:
                _copyto(buf, value)
        if self._fn(*self._args):
            raise RuntimeError(f"{self.name} returned an error")
        return self._single if self._single is not None else self.outputs

    def bind(self, index: int, array: np.ndarray) -> None:
        """Let input ``index`` read ``array`` itself (no copy): later changes to it are seen by :meth:`call`.

        Parameters
        ----------
        index : int
            Input position (0 for ``x`` of ``leg_ode``).
        array : ndarray
            C-contiguous float64 of the input's size; kept alive by this object.
        """
        size = self.signature.in_sizes[index]
        if not (isinstance(array, np.ndarray) and array.dtype == np.float64 and array.flags.c_contiguous
                and array.size == size):
            raise ValueError(f"input {index} of {self.name} needs a C-contiguous float64 array of {size} entries")
        inputs = list(self.inputs)
        inputs[index] = array
        self.inputs = tuple(inputs)
        self._arg[index] = array.ctypes.data

    def __del__(self):
        release = getattr(self, "_release", None)
        if release is not None:
            release(self._mem)


@dataclass(frozen=True)
class BatchOptions:
    """How the batched driver is compiled and run.

    Attributes
    ----------
    threads : int or None
        OpenMP threads (None: every core this process may use; 1: no OpenMP).
    inline : bool
        Compile the driver and the generated source as one translation unit,
        so the compiler may inline the generated function into the loop.
    flags : tuple of str
        Extra compiler flags (appended after the project's C flags).
    """

    threads: int | None = None
    inline: bool = True
    flags: tuple[str, ...] = ("-O3", "-fno-math-errno")


_DRIVER = """\
/* Batched evaluation of the generated function {name}: a loop over points that calls it.
 * Written by prosthesis_sym.runtime.fastcall; the model is in the generated source. */
{include}
#define N_IN {n_in}
#define N_OUT {n_out}
#define SZ_ARG {sz_arg}
#define SZ_RES {sz_res}
#define SZ_IW {sz_iw}
#define SZ_W {sz_w}

CASADI_SYMBOL_EXPORT int {name}_batch(long long n, const double** in, const long long* in_stride,
                                      double** out, const long long* out_stride, int threads);

CASADI_SYMBOL_EXPORT int {name}_batch(long long n, const double** in, const long long* in_stride,
                                      double** out, const long long* out_stride, int threads) {{
  int failed = 0;
  (void)threads;
#ifdef _OPENMP
#pragma omp parallel num_threads(threads) if(n > 2000) reduction(|:failed)
#endif
  {{
    long long i;
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
    for (i = 0; i < n; ++i) {{
      /* Per-point pointer arrays, local to the loop body, so that the compiler can replace them by scalars
       * once the generated function is inlined. */
      const casadi_real* arg[SZ_ARG];
      casadi_real* res[SZ_RES];
      casadi_int iw[SZ_IW];
      casadi_real w[SZ_W];
      int k;
      for (k = 0; k < SZ_ARG; ++k) arg[k] = k < N_IN ? in[k] + i * in_stride[k] : 0;
      for (k = 0; k < SZ_RES; ++k) res[k] = k < N_OUT ? out[k] + i * out_stride[k] : 0;
      failed |= {name}(arg, res, iw, w, 0);
    }}
  }}
  return failed;
}}
"""

_EXTERN_PROLOGUE = """\
#include <stddef.h>
#define casadi_real double
#define casadi_int long long int
#define CASADI_SYMBOL_EXPORT
int {name}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
"""


def _build_driver(sig: _Signature, library: Path, options: BatchOptions) -> Path:
    source = generated_dir() / manifest()["c_sources"][0]
    if options.inline:
        include = f'#include "{source}"'
    else:
        include = _EXTERN_PROLOGUE.format(name=sig.name)
    text = _DRIVER.format(name=sig.name, include=include, n_in=len(sig.in_sizes), n_out=len(sig.out_sizes),
                          sz_arg=max(sig.sz_arg, 1), sz_res=max(sig.sz_res, 1), sz_iw=max(sig.sz_iw, 1),
                          sz_w=max(sig.sz_w, 1))
    flags = list(options.flags)
    if options.threads != 1:
        flags.append("-fopenmp")
    return _compile_driver(f"batch_{sig.name}", text, flags, depends=source)


class BatchedFunction:
    """A generated function evaluated at many points in one call from Python.

    Parameters
    ----------
    name : str
        A generated function, e.g. ``"leg_ode"``.
    options : BatchOptions, optional

    Notes
    -----
    Each input is either one point (broadcast to every point, e.g. the
    parameters) or an array of shape ``(n, size)``, C-contiguous, one point
    per row. Outputs have shape ``(n, size)``.

    Examples
    --------
    >>> import numpy as np
    >>> from prosthesis_sym.parameters import leg_preset
    >>> f = BatchedFunction("leg_ode")
    >>> xdot = f(np.zeros((1000, 4)), np.zeros((1000, 2)), leg_preset().vector())
    >>> xdot.shape
    (1000, 4)
    """

    def __init__(self, name: str, options: BatchOptions = BatchOptions()):
        library = compiled_library()
        self.signature = sig = _signature(ctypes.CDLL(str(library)), name)
        self.name = name
        self.options = options
        self.threads = default_threads() if options.threads is None else int(options.threads)
        # RTLD_GLOBAL: a driver that is not inlined resolves the generated function from this library.
        self._model = ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)
        self._lib = ctypes.CDLL(str(_build_driver(sig, library, options)))
        self._fn = getattr(self._lib, f"{name}_batch")
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p, ctypes.c_int]
        n_in, n_out = len(sig.in_sizes), len(sig.out_sizes)
        self._in_ptr = (ctypes.c_void_p * n_in)()
        self._in_stride = (ctypes.c_longlong * n_in)()
        self._out_ptr = (ctypes.c_void_p * n_out)()
        self._out_stride = (ctypes.c_longlong * n_out)(*sig.out_sizes)

    def __call__(self, *args, out=None):
        """Evaluate at every point; returns the output array(s), shape ``(n, size)``.

        Parameters
        ----------
        *args : array_like
            One per input, each of shape ``(size,)`` (broadcast) or ``(n, size)``.
        out : ndarray or tuple of ndarray, optional
            Preallocated C-contiguous outputs of shape ``(n, size)`` (avoids an allocation).
        """
        sig = self.signature
        if len(args) != len(sig.in_sizes):
            raise TypeError(f"{self.name} takes {len(sig.in_sizes)} arguments, got {len(args)}")
        arrays, n = [], None
        for i, (value, size) in enumerate(zip(args, sig.in_sizes)):
            a = np.ascontiguousarray(value, dtype=float)
            if a.ndim == 2 and a.shape[1] == size:
                if n is not None and a.shape[0] != n:
                    raise ValueError(f"input {i} has {a.shape[0]} points, another has {n}")
                n = a.shape[0]
                self._in_stride[i] = size
            elif a.size == size:
                self._in_stride[i] = 0
            else:
                raise ValueError(f"input {i} must have shape ({size},) or (n, {size}), got {a.shape}")
            arrays.append(a)
            self._in_ptr[i] = a.ctypes.data
        n = 1 if n is None else n
        if out is None:
            outs = tuple(np.empty((n, size)) for size in sig.out_sizes)
        else:
            outs = (out,) if isinstance(out, np.ndarray) else tuple(out)
            for o, size in zip(outs, sig.out_sizes):
                if o.shape != (n, size) or o.dtype != np.float64 or not o.flags.c_contiguous:
                    raise ValueError(f"out must be C-contiguous float64 of shape ({n}, {size})")
        for i, o in enumerate(outs):
            self._out_ptr[i] = o.ctypes.data
        if self._fn(n, self._in_ptr, self._in_stride, self._out_ptr, self._out_stride, self.threads):
            raise RuntimeError(f"{self.name} returned an error at some point")
        return outs[0] if len(outs) == 1 else outs


_ACCUMULATE = """\
/* Repeated steps of the generated function {name}: x_(k+1) = {name}(x_k, other inputs), in a C loop.
 * Written by prosthesis_sym.runtime.fastcall; the model and the step are in the generated source. */
#include "{source}"

CASADI_SYMBOL_EXPORT int {name}_accumulate(long long steps, long long every, const double* x0,
                                           const double** in, double* out);

CASADI_SYMBOL_EXPORT int {name}_accumulate(long long steps, long long every, const double* x0,
                                           const double** in, double* out) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  casadi_real a[{nx}], b[{nx}];
  casadi_real* cur = a;
  casadi_real* nxt = b;
  casadi_real* tmp;
  long long k;
  int i, failed = 0;
  for (i = 0; i < {sz_arg}; ++i) arg[i] = i < {n_in} ? in[i] : 0;
  for (i = 0; i < {sz_res}; ++i) res[i] = 0;
  for (i = 0; i < {nx}; ++i) cur[i] = out[i] = x0[i];
  for (k = 1; k <= steps; ++k) {{
    arg[0] = cur;
    res[0] = nxt;
    failed |= {name}(arg, res, iw, w, 0);
    tmp = cur; cur = nxt; nxt = tmp;
    if (k % every == 0)
      for (i = 0; i < {nx}; ++i) out[(k / every) * {nx} + i] = cur[i];
  }}
  return failed;
}}
"""


class StepAccumulator:
    """Iterate a generated step function (e.g. ``leg_rk4_step``) in a C loop: ``x <- step(x, ...)``.

    Parameters
    ----------
    name : str
        A generated function whose first input and first output are the state, e.g. ``"leg_rk4_step"``.
    flags : tuple of str
        Extra compiler flags.

    Examples
    --------
    >>> from prosthesis_sym.parameters import leg_preset
    >>> rk4 = StepAccumulator("leg_rk4_step")
    >>> xs = rk4([0.1, 0, 0, 0], 1000, 10, [0.0, 0.0], leg_preset().vector(), [1e-3])
    >>> xs.shape
    (101, 4)
    """

    def __init__(self, name: str, flags: tuple[str, ...] = ("-O3", "-fno-math-errno")):
        library = compiled_library()
        self.signature = sig = _signature(ctypes.CDLL(str(library)), name)
        if sig.in_sizes[0] != sig.out_sizes[0]:
            raise ValueError(f"{name}: the first input and output must both be the state")
        self.name = name
        source = generated_dir() / manifest()["c_sources"][0]
        text = _ACCUMULATE.format(name=name, source=source, sz_arg=max(sig.sz_arg, 1), sz_res=max(sig.sz_res, 1),
                                  sz_iw=max(sig.sz_iw, 1), sz_w=max(sig.sz_w, 1), nx=sig.in_sizes[0],
                                  n_in=len(sig.in_sizes))
        self._lib = ctypes.CDLL(str(_compile_driver(f"accumulate_{name}", text, flags, depends=source)))
        self._fn = getattr(self._lib, f"{name}_accumulate")
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_longlong, ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p]

    def __call__(self, x0, steps: int, every: int, *others) -> np.ndarray:
        """States after every ``every`` steps, from ``x0`` (row 0) to step ``steps``: shape ``(steps // every + 1, nx)``.

        Parameters
        ----------
        x0 : array_like
            Initial state.
        steps, every : int
            Number of steps; keep one state every ``every`` steps (``steps`` a multiple of ``every``).
        *others : array_like
            The remaining inputs of the step function, held over every step (e.g. ``u, p, h``).
        """
        sig = self.signature
        if steps < 1 or every < 1 or steps % every:
            raise ValueError(f"steps ({steps}) must be a positive multiple of every ({every})")
        if len(others) != len(sig.in_sizes) - 1:
            raise TypeError(f"{self.name} takes {len(sig.in_sizes) - 1} inputs after the state")
        x0 = np.ascontiguousarray(x0, dtype=float)
        arrays = [x0]
        for value, size in zip(others, sig.in_sizes[1:]):
            a = np.ascontiguousarray(value, dtype=float)
            if a.size != size:
                raise ValueError(f"an input of {self.name} needs {size} entries, got {a.size}")
            arrays.append(a)
        if x0.size != sig.in_sizes[0]:
            raise ValueError(f"the state of {self.name} has {sig.in_sizes[0]} entries, got {x0.size}")
        ptrs = (ctypes.c_void_p * len(arrays))(*(a.ctypes.data for a in arrays))
        out = np.empty((steps // every + 1, sig.in_sizes[0]))
        if self._fn(steps, every, x0.ctypes.data, ptrs, out.ctypes.data):
            raise RuntimeError(f"{self.name} returned an error")
        return out


_HELD_RK4 = """\
/* Fixed-step RK4 of the generated ODE {ode}(x, w(t), held, p) over one sampling period, with the input w(t) a
 * Fourier series of time (the prescribed hip acceleration) and, optionally, quadratures of chosen outputs of
 * {quad}(x, held, p). Written by prosthesis_sym.runtime.fastcall; the model is in the generated source. */
#include <math.h>
#include "{source}"

#define NX {nx}
#define NQ {nq}
#define NA (NX + NQ)
#define SZ_ARG {sz_arg}
#define SZ_RES {sz_res}
#define SZ_IW {sz_iw}
#define SZ_W {sz_w}

#if NQ > 0
static const int quad_index[{nq_alloc}] = {{{quad_index}}};
#endif

static int held_rhs(const casadi_real* x, double t, const casadi_real* held, const casadi_real* p,
                    const double* coef, int harmonics, double omega, casadi_real* dx,
                    const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w) {{
  double forcing = 0.0;
  int k;
  for (k = 1; k <= harmonics; ++k) {{
    double kw = k * omega;
    forcing -= kw * kw * (coef[2 * k - 1] * cos(kw * t) + coef[2 * k] * sin(kw * t));
  }}
  for (k = 0; k < SZ_ARG; ++k) arg[k] = 0;
  for (k = 0; k < SZ_RES; ++k) res[k] = 0;
  arg[0] = x; arg[1] = &forcing; arg[2] = held; arg[3] = p; res[0] = dx;
  if ({ode}(arg, res, iw, w, 0)) return 1;
#if NQ > 0
  {{
    casadi_real y[{ny}];
    for (k = 0; k < SZ_ARG; ++k) arg[k] = 0;
    arg[0] = x; arg[1] = held; arg[2] = p; res[0] = y;
    if ({quad}(arg, res, iw, w, 0)) return 1;
    for (k = 0; k < NQ; ++k) dx[NX + k] = y[quad_index[k]];
  }}
#endif
  return 0;
}}

CASADI_SYMBOL_EXPORT int {tag}_advance(long long steps, double h, double t0, double* x, const double* held,
                                      const double* p, const double* coef, int harmonics, double omega);

CASADI_SYMBOL_EXPORT int {tag}_advance(long long steps, double h, double t0, double* x, const double* held,
                                      const double* p, const double* coef, int harmonics, double omega) {{
  const casadi_real* arg[SZ_ARG];
  casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW];
  casadi_real w[SZ_W];
  casadi_real k1[NA], k2[NA], k3[NA], k4[NA], tmp[NA];
  long long s;
  int i;
  for (s = 0; s < steps; ++s) {{
    double t = t0 + s * h;
    if (held_rhs(x, t, held, p, coef, harmonics, omega, k1, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
    if (held_rhs(tmp, t + 0.5 * h, held, p, coef, harmonics, omega, k2, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
    if (held_rhs(tmp, t + 0.5 * h, held, p, coef, harmonics, omega, k3, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + h * k3[i];
    if (held_rhs(tmp, t + h, held, p, coef, harmonics, omega, k4, arg, res, iw, w)) return 1;
    for (i = 0; i < NA; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  }}
  for (i = 0; i < NA; ++i)
    if (!isfinite(x[i])) return 2;
  return 0;
}}
"""


class HeldRK4:
    """Classical RK4 of a generated ODE over one sampling period, in C, with the controller's output held.

    The ODE is a generated function ``ode(x, w, held, p) -> xdot`` whose second
    input ``w`` is a prescribed function of time given as a Fourier series
    (the hip acceleration of ``knee_mr_ode`` and ``knee_torque_ode``:
    ``w(t) = -sum_k (k omega)^2 (a_k cos(k omega t) + b_k sin(k omega t))``,
    coefficients ``(c0, a1, b1, ..., aH, bH)`` of the angle series), and
    ``held`` the controller's output held over the period (a voltage, a torque).
    Optionally, entries ``quad_index`` of ``quad(x, held, p)`` are integrated
    alongside as quadratures, appended to the state.

    One call advances the state in place by ``steps`` steps of ``h``; the C
    driver includes the generated source, so the model is never retyped.

    Parameters
    ----------
    ode : str
        e.g. ``"knee_mr_ode"``.
    quad : str, optional
        e.g. ``"knee_mr_outputs"``.
    quad_index : tuple of int
        Which outputs of ``quad`` to integrate.
    flags : tuple of str
        Extra compiler flags.

    Attributes
    ----------
    state : ndarray
        The state buffer ``(x, quadratures)``, advanced in place by :meth:`advance`.
    held, p, coef : ndarray
        Input buffers: write into them (or use :meth:`set_parameters`).
    """

    def __init__(self, ode: str, quad: str | None = None, quad_index: tuple[int, ...] = (),
                 harmonics: int = 6, flags: tuple[str, ...] = ("-O2", "-fno-math-errno")):
        library = compiled_library()
        lib = ctypes.CDLL(str(library))
        sig = _signature(lib, ode)
        if len(sig.in_sizes) != 4 or sig.in_sizes[1] != 1 or sig.out_sizes[0] != sig.in_sizes[0]:
            raise ValueError(f"{ode} must be ode(x, w, held, p) -> xdot with a scalar w")
        sizes = [sig]
        ny = 1
        if quad is not None:
            qsig = _signature(lib, quad)
            if len(qsig.in_sizes) != 3 or qsig.in_sizes[0] != sig.in_sizes[0] or qsig.in_sizes[1:] != sig.in_sizes[2:]:
                raise ValueError(f"{quad} must take (x, held, p) of {ode}")
            ny = qsig.out_sizes[0]
            if any(not 0 <= i < ny for i in quad_index):
                raise ValueError(f"quad_index {quad_index} outside the {ny} outputs of {quad}")
            sizes.append(qsig)
        elif quad_index:
            raise ValueError("quad_index without quad")
        self.ode, self.quad, self.quad_index = ode, quad, tuple(int(i) for i in quad_index)
        self.nx, self.nq = sig.in_sizes[0], len(self.quad_index)
        source = generated_dir() / manifest()["c_sources"][0]
        tag = f"{ode}_rk4"
        text = _HELD_RK4.format(
            ode=ode, quad=quad or ode, source=source, nx=self.nx, nq=self.nq, nq_alloc=max(self.nq, 1),
            quad_index=", ".join(map(str, self.quad_index)) or "0", ny=ny, tag=tag,
            sz_arg=max(max(s.sz_arg for s in sizes), 4), sz_res=max(max(s.sz_res for s in sizes), 1),
            sz_iw=max(max(s.sz_iw for s in sizes), 1), sz_w=max(max(s.sz_w for s in sizes), 1))
        self._lib = ctypes.CDLL(str(_compile_driver(f"heldrk4_{tag}", text, flags, depends=source)))
        fn = getattr(self._lib, f"{tag}_advance")
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_longlong, ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
                       ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_double]
        self._fn = fn
        self.state = np.zeros(self.nx + self.nq)
        self.held = np.zeros(sig.in_sizes[2])
        self.p = np.zeros(sig.in_sizes[3])
        self.coef = np.zeros(2 * harmonics + 1)
        self.harmonics = int(harmonics)
        self.omega = 0.0
        self._ptrs = (self.state.ctypes.data, self.held.ctypes.data, self.p.ctypes.data, self.coef.ctypes.data)

    def set_parameters(self, p, coef, omega: float) -> None:
        """Parameters of the ODE, the Fourier coefficients ``(c0, a1, b1, ...)`` and frequency [rad/s] of w(t)."""
        coef = np.asarray(coef, float)
        if coef.size != self.coef.size:
            raise ValueError(f"need {self.coef.size} Fourier coefficients ({self.harmonics} harmonics), got {coef.size}")
        _copyto(self.p, p)
        _copyto(self.coef, coef)
        self.omega = float(omega)

    def advance(self, steps: int, h: float, t0: float) -> np.ndarray:
        """``steps`` RK4 steps of ``h`` [s] from time ``t0`` [s] on :attr:`state` (in place); returns it.

        Raises
        ------
        FloatingPointError
            The state is no longer finite (the step diverged).
        """
        s, v, p, c = self._ptrs
        code = self._fn(steps, h, t0, s, v, p, c, self.harmonics, self.omega)
        if code == 2:
            raise FloatingPointError(f"{self.ode}: the RK4 state is not finite after the step from t = {t0:.6g} s")
        if code:
            raise RuntimeError(f"{self.ode} returned an error")
        return self.state
