/* trampoline.c: one-argument trampoline into a CasADi generated function. A template of
 * prosthesis_sym.runtime.fastcall (it has no placeholders); call.py renders and compiles it.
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
