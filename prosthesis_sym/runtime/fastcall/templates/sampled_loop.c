/* sampled_loop.c: the sampled-and-held knee loop on the leg, many runs in one call. Per sampling period the
 * controller's difference equation u[k] = sum_i b_i e[k-i] - sum_i a_i u[k-i] on e[k] = r - x[output], then
 * ${substeps_name} steps of the generated ${function}(x, u, p, h) with u[k] + d[k] held on the input, the output
 * kept after every step. A template rendered by prosthesis_sym.runtime.fastcall (stepping.py); the model and its
 * RK4 step are in the generated source. */
#include <math.h>
#include "${source}"

#define NX ${nx}
#define NU ${nu}
#define NP ${np}
#define ORDER ${order}
#define NC (2 * ORDER + 2)

CASADI_SYMBOL_EXPORT int ${tag}_run(long long runs, long long samples, long long substeps, double h,
                                   long long output, long long input, double diverged, const double* p,
                                   const double* coef, const double* d, double* y, double* u, double* fine);

/* Run r: parameters p[r NP..], coefficients coef[r NC..] = (b_0..b_ORDER, a_1..a_ORDER, reference),
 * disturbance d[r samples..]; outputs y[r samples..], u[r samples..] and fine[r samples substeps..] (the output
 * after each step of period k at k substeps + j). After the output leaves |y| < diverged or turns non-finite,
 * the rest of the run is NaN (the sample that left is kept). Returns 1 if a generated call failed. */
CASADI_SYMBOL_EXPORT int ${tag}_run(long long runs, long long samples, long long substeps, double h,
                                   long long output, long long input, double diverged, const double* p,
                                   const double* coef, const double* d, double* y, double* u, double* fine) {
  const casadi_real* arg[${sz_arg}];
  casadi_real* res[${sz_res}];
  casadi_int iw[${sz_iw}];
  casadi_real w[${sz_w}];
  casadi_real x[NX], xn[NX], forces[NU];
  double e_past[ORDER + 1], u_past[ORDER + 1];
  long long r, k, j;
  int i, failed = 0;
  for (i = 0; i < ${sz_arg}; ++i) arg[i] = 0;
  for (i = 0; i < ${sz_res}; ++i) res[i] = 0;
  for (r = 0; r < runs; ++r) {
    const double* pr = p + r * NP;
    const double* c = coef + r * NC;
    const double* dr = d + r * samples;
    double* yr = y + r * samples;
    double* ur = u + r * samples;
    double* fr = fine + r * samples * substeps;
    int alive = 1;
    for (i = 0; i < NX; ++i) x[i] = 0.0;
    for (i = 0; i <= ORDER; ++i) e_past[i] = u_past[i] = 0.0;
    for (k = 0; k < samples; ++k) {
      double out, e, cmd;
      if (!alive) {
        yr[k] = ur[k] = NAN;
        for (j = 0; j < substeps; ++j) fr[k * substeps + j] = NAN;
        continue;
      }
      out = x[output];
      e = c[NC - 1] - out;
      cmd = c[0] * e;
      for (i = 1; i <= ORDER; ++i) cmd += c[i] * e_past[i - 1] - c[ORDER + i] * u_past[i - 1];
      yr[k] = out;
      ur[k] = cmd;
      for (i = ORDER - 1; i > 0; --i) {
        e_past[i] = e_past[i - 1];
        u_past[i] = u_past[i - 1];
      }
      e_past[0] = e;
      u_past[0] = cmd;
      if (!(isfinite(out) && fabs(out) < diverged)) {
        alive = 0;
        for (j = 0; j < substeps; ++j) fr[k * substeps + j] = NAN;
        continue;
      }
      for (i = 0; i < NU; ++i) forces[i] = 0.0;
      forces[input] = cmd + dr[k];
      for (j = 0; j < substeps; ++j) {
        arg[0] = x; arg[1] = forces; arg[2] = pr; arg[3] = &h; res[0] = xn;
        failed |= ${function}(arg, res, iw, w, 0);
        for (i = 0; i < NX; ++i) x[i] = xn[i];
        fr[k * substeps + j] = x[output];
      }
    }
  }
  return failed;
}
