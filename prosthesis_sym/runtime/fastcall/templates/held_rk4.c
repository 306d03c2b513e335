/* held_rk4.c: fixed-step RK4 of the generated ODE ${ode}(x, w(t), held, p) over one sampling period, with the
 * input w(t) a Fourier series of time (the prescribed hip acceleration) and, optionally, quadratures of chosen
 * outputs of ${quad}(x, held, p). A template rendered by prosthesis_sym.runtime.fastcall (stepping.py); the model
 * is in the generated source. */
#include <math.h>
#include "${source}"

#define NX ${nx}
#define NQ ${nq}
#define NA (NX + NQ)
#define SZ_ARG ${sz_arg}
#define SZ_RES ${sz_res}
#define SZ_IW ${sz_iw}
#define SZ_W ${sz_w}

#if NQ > 0
static const int quad_index[${nq_alloc}] = {${quad_index}};
#endif

static int held_rhs(const casadi_real* x, double t, const casadi_real* held, const casadi_real* p,
                    const double* coef, int harmonics, double omega, casadi_real* dx,
                    const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w) {
  double forcing = 0.0;
  int k;
  for (k = 1; k <= harmonics; ++k) {
    double kw = k * omega;
    forcing -= kw * kw * (coef[2 * k - 1] * cos(kw * t) + coef[2 * k] * sin(kw * t));
  }
  for (k = 0; k < SZ_ARG; ++k) arg[k] = 0;
  for (k = 0; k < SZ_RES; ++k) res[k] = 0;
  arg[0] = x; arg[1] = &forcing; arg[2] = held; arg[3] = p; res[0] = dx;
  if (${ode}(arg, res, iw, w, 0)) return 1;
#if NQ > 0
  {
    casadi_real y[${ny}];
    for (k = 0; k < SZ_ARG; ++k) arg[k] = 0;
    arg[0] = x; arg[1] = held; arg[2] = p; res[0] = y;
    if (${quad}(arg, res, iw, w, 0)) return 1;
    for (k = 0; k < NQ; ++k) dx[NX + k] = y[quad_index[k]];
  }
#endif
  return 0;
}

CASADI_SYMBOL_EXPORT int ${tag}_advance(long long steps, double h, double t0, double* x, const double* held,
                                       const double* p, const double* coef, int harmonics, double omega);

CASADI_SYMBOL_EXPORT int ${tag}_advance(long long steps, double h, double t0, double* x, const double* held,
                                       const double* p, const double* coef, int harmonics, double omega) {
  const casadi_real* arg[SZ_ARG];
  casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW];
  casadi_real w[SZ_W];
  casadi_real k1[NA], k2[NA], k3[NA], k4[NA], tmp[NA];
  long long s;
  int i;
  for (s = 0; s < steps; ++s) {
    double t = t0 + s * h;
    if (held_rhs(x, t, held, p, coef, harmonics, omega, k1, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
    if (held_rhs(tmp, t + 0.5 * h, held, p, coef, harmonics, omega, k2, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
    if (held_rhs(tmp, t + 0.5 * h, held, p, coef, harmonics, omega, k3, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + h * k3[i];
    if (held_rhs(tmp, t + h, held, p, coef, harmonics, omega, k4, arg, res, iw, w)) return 1;
    for (i = 0; i < NA; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  }
  for (i = 0; i < NA; ++i)
    if (!isfinite(x[i])) return 2;
  return 0;
}
