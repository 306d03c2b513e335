static PyObject* py_${name}(PyObject* self, PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames) {
  (void) self;
  return call(&specs[${index}], args, nargs, kwnames);
}
