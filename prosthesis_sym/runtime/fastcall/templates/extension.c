/* extension.c: a CPython extension module over the generated functions. A template of
 * prosthesis_sym.runtime.fastcall, rendered and compiled by extension.py.
 *
 * Each generated function becomes a METH_FASTCALL builtin f(x, u, p, out=None): the arguments must be
 * numpy float64 arrays, C-contiguous and aligned, of exactly the input's shape (size,); their data are
 * handed to the generated function without a copy. The result is a new float64 array of shape (size,)
 * per output (a tuple when there are several), or the caller's out= arrays. The numpy C API is used
 * (rather than the buffer protocol) because PyObject_GetBuffer costs more per argument than checking an
 * ndarray's fields, and because a new output array can only be made fast through it.
 *
 * The work vectors live on the C stack of each call and the GIL is held throughout (releasing it would
 * cost more than the call), so the builtins are reentrant and may be called from any thread. */
#define PY_SSIZE_T_CLEAN
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <Python.h>
#include <numpy/arrayobject.h>

/* The generated functions stay private to this module (compiled with -fvisibility=hidden): a library of
 * the same names loaded with RTLD_GLOBAL (BatchedFunction does) must not interpose on them. */
#define CASADI_SYMBOL_EXPORT
#include "${source}"

typedef int (*casadi_function)(const double** arg, double** res, long long int* iw, double* w, int mem);

struct spec {
  const char* name;
  casadi_function fn;
  int (*checkout)(void);
  int n_in, n_out;
  const npy_intp* in_sizes;
  const npy_intp* out_sizes;
  const npy_intp* out_nnz;               /* nonzeros of a sparse output (0: dense) */
  const npy_intp* const* out_positions;  /* where they go in the dense column-major output (NULL: dense) */
  const char* const* in_names;
  const char* const* out_names;
  int mem;
};

/* Largest work sizes over the functions of this module (at least 1 each). */
#define MAX_ARG ${max_arg}
#define MAX_RES ${max_res}
#define MAX_IW ${max_iw}
#define MAX_W ${max_w}
#define MAX_NNZ ${max_nnz}

${tables}
static struct spec specs[] = {
${specs}
};

static PyObject* shape_of(PyArrayObject* a) {
  int k, nd = PyArray_NDIM(a);
  PyObject* t = PyTuple_New(nd);
  if (t == NULL) return NULL;
  for (k = 0; k < nd; ++k) PyTuple_SET_ITEM(t, k, PyLong_FromSsize_t((Py_ssize_t) PyArray_DIM(a, k)));
  return t;
}

/* Check one array argument; on failure set TypeError/ValueError naming the function, the argument and the
 * expected shape, and return NULL. */
static double* checked(const struct spec* s, const char* what, const char* name, PyObject* obj, npy_intp size,
                       int writeable) {
  PyArrayObject* a;
  if (!PyArray_Check(obj)) {
    PyErr_Format(PyExc_TypeError, "%s(): %s %s must be a numpy.ndarray of float64 with shape (%zd,), got %s",
                 s->name, what, name, (Py_ssize_t) size, Py_TYPE(obj)->tp_name);
    return NULL;
  }
  a = (PyArrayObject*) obj;
  if (PyArray_TYPE(a) != NPY_DOUBLE) {
    PyErr_Format(PyExc_TypeError, "%s(): %s %s must have dtype float64 and shape (%zd,), got dtype %R",
                 s->name, what, name, (Py_ssize_t) size, (PyObject*) PyArray_DESCR(a));
    return NULL;
  }
  if (PyArray_NDIM(a) != 1 || PyArray_DIM(a, 0) != size) {
    PyObject* shape = shape_of(a);
    if (shape != NULL) {
      PyErr_Format(PyExc_ValueError, "%s(): %s %s must have shape (%zd,), got shape %R", s->name, what, name,
                   (Py_ssize_t) size, shape);
      Py_DECREF(shape);
    }
    return NULL;
  }
  if (!PyArray_IS_C_CONTIGUOUS(a) || !PyArray_ISALIGNED(a)) {
    PyErr_Format(PyExc_ValueError, "%s(): %s %s must be C-contiguous and aligned, shape (%zd,) (it is used "
                 "without a copy)", s->name, what, name, (Py_ssize_t) size);
    return NULL;
  }
  if (writeable && !PyArray_ISWRITEABLE(a)) {
    PyErr_Format(PyExc_ValueError, "%s(): %s %s must be writeable", s->name, what, name);
    return NULL;
  }
  return (double*) PyArray_DATA(a);
}

static int overlaps(const double* a, npy_intp na, const double* b, npy_intp nb) {
  return a < b + nb && b < a + na;
}

static PyObject* call(const struct spec* s, PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames) {
  const double* arg[MAX_ARG];
  double* res[MAX_RES];
  long long int iw[MAX_IW];
  double w[MAX_W];
  double nonzeros[MAX_NNZ];  /* the sparse outputs' nonzeros, scattered into the dense arrays after the call */
  double* dense[MAX_RES] = {NULL};
  PyObject* out = NULL;
  PyObject* result;
  int i, j;
  if (kwnames != NULL) {
    Py_ssize_t k, nkw = PyTuple_GET_SIZE(kwnames);
    for (k = 0; k < nkw; ++k) {
      PyObject* key = PyTuple_GET_ITEM(kwnames, k);
      if (PyUnicode_CompareWithASCIIString(key, "out") != 0) {
        PyErr_Format(PyExc_TypeError, "%s() got an unexpected keyword argument %R (only out= is accepted)",
                     s->name, key);
        return NULL;
      }
      out = args[nargs + k];
    }
    if (out == Py_None) out = NULL;
  }
  if (nargs != s->n_in) {
    PyErr_Format(PyExc_TypeError, "%s() takes %d positional arguments, got %zd", s->name, s->n_in, nargs);
    return NULL;
  }
  for (i = 0; i < s->n_in; ++i) {
    arg[i] = checked(s, "argument", s->in_names[i], args[i], s->in_sizes[i], 0);
    if (arg[i] == NULL) return NULL;
  }
  if (out == NULL) {
    if (s->n_out == 1) {
      result = PyArray_EMPTY(1, (npy_intp*) &s->out_sizes[0], NPY_DOUBLE, 0);
      if (result == NULL) return NULL;
      res[0] = (double*) PyArray_DATA((PyArrayObject*) result);
    } else {
      result = PyTuple_New(s->n_out);
      if (result == NULL) return NULL;
      for (j = 0; j < s->n_out; ++j) {
        PyObject* o = PyArray_EMPTY(1, (npy_intp*) &s->out_sizes[j], NPY_DOUBLE, 0);
        if (o == NULL) {
          Py_DECREF(result);
          return NULL;
        }
        PyTuple_SET_ITEM(result, j, o);
        res[j] = (double*) PyArray_DATA((PyArrayObject*) o);
      }
    }
  } else {
    if (s->n_out == 1 && !PyTuple_Check(out)) {
      res[0] = checked(s, "out", s->out_names[0], out, s->out_sizes[0], 1);
      if (res[0] == NULL) return NULL;
    } else {
      if (!PyTuple_Check(out) || PyTuple_GET_SIZE(out) != s->n_out) {
        PyErr_Format(PyExc_TypeError, "%s(): out must be a tuple of %d float64 arrays", s->name, s->n_out);
        return NULL;
      }
      for (j = 0; j < s->n_out; ++j) {
        res[j] = checked(s, "out", s->out_names[j], PyTuple_GET_ITEM(out, j), s->out_sizes[j], 1);
        if (res[j] == NULL) return NULL;
      }
    }
    /* The generated code may write an output entry before it has read every input entry. */
    for (j = 0; j < s->n_out; ++j) {
      for (i = 0; i < s->n_in; ++i) {
        if (overlaps(res[j], s->out_sizes[j], arg[i], s->in_sizes[i])) {
          PyErr_Format(PyExc_ValueError, "%s(): out %s overlaps argument %s", s->name, s->out_names[j],
                       s->in_names[i]);
          return NULL;
        }
      }
    }
    result = out;
    Py_INCREF(result);
  }
  {
    double* next = nonzeros;
    for (j = 0; j < s->n_out; ++j) {
      dense[j] = res[j];
      if (s->out_positions[j] != NULL) {
        res[j] = next;
        next += s->out_nnz[j];
      }
    }
  }
  if (s->fn(arg, res, iw, w, s->mem) != 0) {
    Py_DECREF(result);
    PyErr_Format(PyExc_RuntimeError, "%s returned an error", s->name);
    return NULL;
  }
  for (j = 0; j < s->n_out; ++j) {
    if (s->out_positions[j] != NULL) {
      npy_intp k;
      for (k = 0; k < s->out_sizes[j]; ++k) dense[j][k] = 0.0;
      for (k = 0; k < s->out_nnz[j]; ++k) dense[j][s->out_positions[j][k]] = res[j][k];
    }
  }
  return result;
}

${stubs}

static PyMethodDef methods[] = {
${methods}
  {NULL, NULL, 0, NULL}
};

static int exec_module(PyObject* module) {
  size_t i;
  (void) module;
  for (i = 0; i < sizeof specs / sizeof specs[0]; ++i) specs[i].mem = specs[i].checkout();
  return 0;
}

static PyModuleDef_Slot slots[] = {
  {Py_mod_exec, (void*) exec_module},
  {0, NULL}
};

static struct PyModuleDef module_def = {
  PyModuleDef_HEAD_INIT, "${module}", "The generated functions as METH_FASTCALL builtins (prosthesis_sym.runtime.fastcall.extension).",
  0, methods, slots, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit_${module}(void);
PyMODINIT_FUNC PyInit_${module}(void) {
  if (_import_array() < 0) return NULL;
  return PyModuleDef_Init(&module_def);
}
