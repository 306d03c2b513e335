/* soa_batch.c: the structure-of-arrays functions of the generated source, compiled to be vectorized, and a
 * driver that runs one of them over many points in chunks (on several threads with OpenMP). A template of
 * prosthesis_sym.runtime.fastcall, rendered and compiled by soa.py.
 *
 * Vector math: glibc's libmvec has SIMD versions of sin, cos, exp, log and pow that keep IEEE semantics
 * (a NaN argument gives NaN); math.h declares them only under -ffast-math, which must not touch the model
 * code, so they are declared here. The elementary functions are not treated as builtins (-fno-builtin-sin
 * ...), so GCC cannot merge sin(a) and cos(a) into sincos, which has no vector version. */
#include <math.h>
#include <stdlib.h>
#if defined(PROSTHESIS_SOA_VECTORIZE) && defined(__GNUC__) && defined(__x86_64__) && defined(__GLIBC__) && \
    (__GLIBC__ > 2 || __GLIBC_MINOR__ >= 22)
#pragma omp declare simd notinbranch
extern double sin(double);
#pragma omp declare simd notinbranch
extern double cos(double);
#pragma omp declare simd notinbranch
extern double exp(double);
#pragma omp declare simd notinbranch
extern double log(double);
#pragma omp declare simd notinbranch
extern double pow(double, double);
#endif

#include "${source}"

typedef int (*soa_function)(long long int n, const double* const* arg, const long long int* ld_arg,
                            double* const* res, const long long int* ld_res);

#define MAX_IN ${max_in}
#define MAX_OUT ${max_out}
#define CHUNK ${chunk}

int prosthesis_soa_batch(soa_function fn, long long int n, int n_in, const long long int* in_size,
                         const double* const* in, const long long int* ld_in, int n_out, double* const* out,
                         const long long int* ld_out, int threads);

/* Input k is either n points (ld_in[k] >= n) or one point broadcast to all (ld_in[k] == 0): it is then copied
 * into a tile of CHUNK identical columns (read-only, shared by the threads), so that the generated loop
 * reads every argument the same way. Chunks are handed out dynamically (8 at a time), so that a core shared
 * with another process does not hold the others up. Returns nonzero if an allocation or a call failed. */
int prosthesis_soa_batch(soa_function fn, long long int n, int n_in, const long long int* in_size,
                         const double* const* in, const long long int* ld_in, int n_out, double* const* out,
                         const long long int* ld_out, int threads) {
  int failed = 0, k;
  long long int c, chunks = (n + CHUNK - 1) / CHUNK;
  double* tile[MAX_IN];
  (void) threads;
  if (n_in > MAX_IN || n_out > MAX_OUT) return 1;
  for (k = 0; k < n_in; ++k) {
    tile[k] = NULL;
    if (ld_in[k] == 0) {
      long long int j, i;
      tile[k] = (double*) malloc(sizeof(double) * (size_t) (in_size[k] * CHUNK + 1));
      if (tile[k] == NULL) {
        failed = 1;
        continue;
      }
      for (j = 0; j < in_size[k]; ++j)
        for (i = 0; i < CHUNK; ++i) tile[k][j * CHUNK + i] = in[k][j];
    }
  }
  if (!failed) {
#ifdef _OPENMP
#pragma omp parallel for num_threads(threads) if(n > 4 * CHUNK) schedule(dynamic, 8) reduction(|:failed)
#endif
    for (c = 0; c < chunks; ++c) {
      const double* arg[MAX_IN];
      long long int ld_arg[MAX_IN];
      double* res[MAX_OUT];
      long long int start = c * CHUNK, m = n - start < CHUNK ? n - start : CHUNK;
      int j;
      for (j = 0; j < n_in; ++j) {
        arg[j] = ld_in[j] == 0 ? tile[j] : in[j] + start;
        ld_arg[j] = ld_in[j] == 0 ? CHUNK : ld_in[j];
      }
      for (j = 0; j < n_out; ++j) res[j] = out[j] + start;
      failed |= fn(m, arg, ld_arg, res, ld_out);
    }
  }
  for (k = 0; k < n_in; ++k) free(tile[k]);
  return failed;
}
