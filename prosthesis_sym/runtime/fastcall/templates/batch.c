/* batch.c: batched evaluation of the generated function ${function}: a loop over points that calls it.
 * A template rendered by prosthesis_sym.runtime.fastcall (batch.py). The model is in the generated source, which
 * the include line below either includes (inlined driver) or declares (extern_prologue.h, linked at load time). */
${include}
#define N_IN ${n_in}
#define N_OUT ${n_out}
#define SZ_ARG ${sz_arg}
#define SZ_RES ${sz_res}
#define SZ_IW ${sz_iw}
#define SZ_W ${sz_w}

CASADI_SYMBOL_EXPORT int ${function}_batch(long long n, const double** in, const long long* in_stride,
                                         double** out, const long long* out_stride, int threads);

CASADI_SYMBOL_EXPORT int ${function}_batch(long long n, const double** in, const long long* in_stride,
                                         double** out, const long long* out_stride, int threads) {
  int failed = 0;
  (void)threads;
#ifdef _OPENMP
#pragma omp parallel num_threads(threads) if(n > 2000) reduction(|:failed)
#endif
  {
    long long i;
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
    for (i = 0; i < n; ++i) {
      /* Per-point pointer arrays, local to the loop body, so that the compiler can replace them by scalars
       * once the generated function is inlined. */
      const casadi_real* arg[SZ_ARG];
      casadi_real* res[SZ_RES];
      casadi_int iw[SZ_IW];
      casadi_real w[SZ_W];
      int k;
      for (k = 0; k < SZ_ARG; ++k) arg[k] = k < N_IN ? in[k] + i * in_stride[k] : 0;
      for (k = 0; k < SZ_RES; ++k) res[k] = k < N_OUT ? out[k] + i * out_stride[k] : 0;
      failed |= ${function}(arg, res, iw, w, 0);
    }
  }
  return failed;
}
