/* accumulate.c: repeated steps of the generated function ${function}: x_(k+1) = ${function}(x_k, other inputs),
 * in a C loop. A template rendered by prosthesis_sym.runtime.fastcall (stepping.py); the model and the step are in
 * the generated source. */
#include "${source}"

CASADI_SYMBOL_EXPORT int ${function}_accumulate(long long steps, long long every, const double* x0,
                                              const double** in, double* out);

CASADI_SYMBOL_EXPORT int ${function}_accumulate(long long steps, long long every, const double* x0,
                                              const double** in, double* out) {
  const casadi_real* arg[${sz_arg}];
  casadi_real* res[${sz_res}];
  casadi_int iw[${sz_iw}];
  casadi_real w[${sz_w}];
  casadi_real a[${nx}], b[${nx}];
  casadi_real* cur = a;
  casadi_real* nxt = b;
  casadi_real* tmp;
  long long k;
  int i, failed = 0;
  for (i = 0; i < ${sz_arg}; ++i) arg[i] = i < ${n_in} ? in[i] : 0;
  for (i = 0; i < ${sz_res}; ++i) res[i] = 0;
  for (i = 0; i < ${nx}; ++i) cur[i] = out[i] = x0[i];
  for (k = 1; k <= steps; ++k) {
    arg[0] = cur;
    res[0] = nxt;
    failed |= ${function}(arg, res, iw, w, 0);
    tmp = cur; cur = nxt; nxt = tmp;
    if (k % every == 0)
      for (i = 0; i < ${nx}; ++i) out[(k / every) * ${nx} + i] = cur[i];
  }
  return failed;
}
