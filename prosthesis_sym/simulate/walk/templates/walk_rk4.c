/* walk_rk4.c: fixed-step RK4 of the generated loaded leg ${rates}(x, u(t, x), held, p) over one sampling period.
 * The wearer's inputs u = (tau_hip, force_x, force_y) are evaluated here at every stage: the hip's PD toward the
 * thigh's reference angle (a Fourier series of time), the other leg's ground reaction on the body (a periodic
 * cubic spline of the phase, in body weights) and the support that holds the body on its path (a PD toward a
 * Fourier path about a constant speed). The knee's power terms, ${rates}' second output, are integrated alongside
 * as quadratures (the damper's work and the alpha term). At the end, the outputs ${outputs}(x, u, held, p) and the
 * inputs are written for the controller's next sample. A template rendered by prosthesis_sym.runtime.fastcall
 * (walking.py); the model is in the generated source, the wearer's layout in the offsets below (the same as
 * walking.py's). */
#include <math.h>
#include "${source}"

#define NX ${nx}
#define NQ ${nq}
#define NA (NX + NQ)
#define NY ${ny}
#define SZ_ARG ${sz_arg}
#define SZ_RES ${sz_res}
#define SZ_IW ${sz_iw}
#define SZ_W ${sz_w}

/* state entries (prosthesis_sym.model.layout.walk_state) */
#define I_HIP_X ${i_hip_x}
#define I_HIP_VX ${i_hip_vx}
#define I_HIP_Y ${i_hip_y}
#define I_HIP_VY ${i_hip_vy}
#define I_THETA1 ${i_theta1}
#define I_OMEGA1 ${i_omega1}

/* the wearer's array (walking.py: WEARER_FIELDS, then the series) */
#define HT ${thigh_harmonics}
#define HP ${path_harmonics}
#define NS ${spline_knots}
#define W_OMEGA 0
#define W_HIP_K 1
#define W_HIP_D 2
#define W_SUPPORT_KX 3
#define W_SUPPORT_DX 4
#define W_SUPPORT_KY 5
#define W_SUPPORT_DY 6
#define W_SPEED 7
#define W_X0 8
#define W_Y0 9
#define W_WEIGHT 10
#define W_T0 11
#define W_THIGH 12
#define W_PATH_X (W_THIGH + 2 * HT + 1)
#define W_PATH_Y (W_PATH_X + 2 * HP + 1)
#define W_OTHER_X (W_PATH_Y + 2 * HP + 1)
#define W_OTHER_Y (W_OTHER_X + 4 * NS)
#define W_SIZE (W_OTHER_Y + 4 * NS)

#define TWO_PI 6.283185307179586

/* f = c0 + sum a_k cos(k w t) + b_k sin(k w t) and its rate; cos and sin of k w t by the angle-sum recurrence. */
static void fourier(const double* c, int harmonics, double omega, double t, double* f, double* df) {
  double c1 = cos(omega * t), s1 = sin(omega * t), ck = c1, sk = s1;
  int k;
  *f = c[0];
  *df = 0.0;
  for (k = 1; k <= harmonics; ++k) {
    double a = c[2 * k - 1], b = c[2 * k], kw = k * omega, next;
    *f += a * ck + b * sk;
    *df += kw * (b * ck - a * sk);
    next = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = next;
  }
}

/* Two series of the same harmonics at the same time (the body's path, forward and up): fourier() of each, with the
 * cosines and sines of k w t computed once for both (the same operations, so the same values to the bit). */
static void fourier_pair(const double* cx, const double* cy, int harmonics, double omega, double t, double* fx,
                         double* dfx, double* fy, double* dfy) {
  double c1 = cos(omega * t), s1 = sin(omega * t), ck = c1, sk = s1;
  int k;
  *fx = cx[0];
  *dfx = 0.0;
  *fy = cy[0];
  *dfy = 0.0;
  for (k = 1; k <= harmonics; ++k) {
    double ax = cx[2 * k - 1], bx = cx[2 * k], ay = cy[2 * k - 1], by = cy[2 * k], kw = k * omega, next;
    *fx += ax * ck + bx * sk;
    *dfx += kw * (bx * ck - ax * sk);
    *fy += ay * ck + by * sk;
    *dfy += kw * (by * ck - ay * sk);
    next = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = next;
  }
}

/* The periodic spline's value at phase in [0, 1): interval i, local coordinate s = phase - i / NS. */
static double spline(const double* c, double phase) {
  int i = (int)(phase * NS);
  double s;
  if (i < 0) i = 0;
  if (i > NS - 1) i = NS - 1;
  s = phase - (double)i / NS;
  c += 4 * i;
  return c[0] + s * (c[1] + s * (c[2] + s * c[3]));
}

/* The wearer's phase in [0, 1]: time since the stride began (W_T0, the last heel strike of the prosthesis) over the
 * stride time, held at 1 while the wearer waits for the prosthetic foot to land. */
static double wearer_phase(const double* wr, double t) {
  double phase = (t - wr[W_T0]) * wr[W_OMEGA] / TWO_PI;
  return phase < 0.0 ? 0.0 : (phase > 1.0 ? 1.0 : phase);
}

/* The wearer's patterns at time t: the parts of the inputs that depend on time alone (the Fourier series and the
 * spline, most of the inputs' cost). RK4's middle stages share their time and each step's last stage is the next
 * step's first, so advance() evaluates them once per distinct time (9 of a sample's 16 stages with 4 steps): the same
 * arithmetic on the same doubles, so the walk is the same to the bit. */
typedef struct {
  double t, th, dth, px, dpx, py, dpy, other_x, other_y;
  int held;
} wearer_pattern;

/* The patterns are functions of the wearer's phase (their rates vanish while it is held); the body's forward progress
 * goes on at W_SPEED. */
static void wearer_patterns(const double* wr, double t, wearer_pattern* pt) {
  double phase = wearer_phase(wr, t), tau = phase * TWO_PI / wr[W_OMEGA];
  pt->t = t;
  pt->held = phase >= 1.0;
  /* The hip does not wait: it goes on into the next stride's pattern (the thigh retracting toward the ground). */
  fourier(wr + W_THIGH, HT, wr[W_OMEGA], t - wr[W_T0], &pt->th, &pt->dth);
  fourier_pair(wr + W_PATH_X, wr + W_PATH_Y, HP, wr[W_OMEGA], tau, &pt->px, &pt->dpx, &pt->py, &pt->dpy);
  if (pt->held) {
    pt->dpx = 0.0;
    pt->dpy = 0.0;
  }
  /* While the wearer waits for the prosthesis to land, the other leg stands: it carries the body's weight and no
   * more (its push-off waits for the heel strike it would follow). */
  pt->other_x = pt->held ? 0.0 : wr[W_WEIGHT] * spline(wr + W_OTHER_X, phase);
  pt->other_y = pt->held ? wr[W_WEIGHT] : wr[W_WEIGHT] * spline(wr + W_OTHER_Y, phase);
}

/* The patterns at time t: pt's own when it holds that time already, else evaluated into it. */
static const wearer_pattern* patterns_at(const double* wr, double t, wearer_pattern* pt) {
  if (pt->t != t) wearer_patterns(wr, t, pt);
  return pt;
}

/* u = (tau_hip, force_x, force_y) at the patterns' time t and state x; extra = (support_x, support_y, other_x,
 * other_y): the support's share (a PD toward the body's path) and the other leg's (Winter's force). */
static void wearer_inputs(const double* wr, const wearer_pattern* pt, const casadi_real* x, double* u, double* extra) {
  extra[0] = wr[W_SUPPORT_KX] * (wr[W_X0] + wr[W_SPEED] * (pt->t - wr[W_T0]) + pt->px - x[I_HIP_X])
             + wr[W_SUPPORT_DX] * (wr[W_SPEED] + pt->dpx - x[I_HIP_VX]);
  extra[1] = wr[W_SUPPORT_KY] * (wr[W_Y0] + pt->py - x[I_HIP_Y]) + wr[W_SUPPORT_DY] * (pt->dpy - x[I_HIP_VY]);
  extra[2] = pt->other_x;
  extra[3] = pt->other_y;
  u[0] = wr[W_HIP_K] * (pt->th - x[I_THETA1]) + wr[W_HIP_D] * (pt->dth - x[I_OMEGA1]);
  u[1] = extra[0] + extra[2];
  u[2] = extra[1] + extra[3];
}

static int rhs(const casadi_real* x, const wearer_pattern* pt, const casadi_real* held, const casadi_real* p,
               const double* wr, casadi_real* dx, const casadi_real** arg, casadi_real** res, casadi_int* iw,
               casadi_real* w) {
  double u[3], extra[4];
  int k;
  wearer_inputs(wr, pt, x, u, extra);
  for (k = 0; k < SZ_ARG; ++k) arg[k] = 0;
  for (k = 0; k < SZ_RES; ++k) res[k] = 0;
  arg[0] = x; arg[1] = u; arg[2] = held; arg[3] = p; res[0] = dx;
#if NQ > 0
  res[1] = dx + NX;
#endif
  return ${rates}(arg, res, iw, w, 0) ? 1 : 0;
}

CASADI_SYMBOL_EXPORT int ${tag}_wearer_size(void);
CASADI_SYMBOL_EXPORT int ${tag}_wearer_size(void) { return W_SIZE; }

CASADI_SYMBOL_EXPORT int ${tag}_advance(long long steps, double h, double t0, double* x, const double* held,
                                       const double* p, const double* wr, double* y, double* u_out);

/* steps RK4 steps of h [s] from t0 [s] on x (state and quadratures, in place); then y = outputs and
 * u_out = (tau_hip, force_x, force_y, support_x, support_y, other_x, other_y) at t0 + steps h. Returns 0, 1 (a
 * function failed) or 2 (the state is no longer finite). */
CASADI_SYMBOL_EXPORT int ${tag}_advance(long long steps, double h, double t0, double* x, const double* held,
                                       const double* p, const double* wr, double* y, double* u_out) {
  const casadi_real* arg[SZ_ARG];
  casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW];
  casadi_real w[SZ_W];
  casadi_real k1[NA], k2[NA], k3[NA], k4[NA], tmp[NA];
  double u[3], extra[4], t = t0;
  /* the patterns at a step's start and end (swapped each step: one step's end is the next one's start, when the two
   * times are the same double) and at its middle; NAN: no time yet */
  wearer_pattern ends[2], middle;
  wearer_pattern *start = &ends[0], *end = &ends[1], *swap;
  long long s;
  int i;
  ends[0].t = ends[1].t = middle.t = NAN;
  for (s = 0; s < steps; ++s) {
    t = t0 + s * h;
    if (rhs(x, patterns_at(wr, t, start), held, p, wr, k1, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
    if (rhs(tmp, patterns_at(wr, t + 0.5 * h, &middle), held, p, wr, k2, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
    if (rhs(tmp, &middle, held, p, wr, k3, arg, res, iw, w)) return 1;
    for (i = 0; i < NX; ++i) tmp[i] = x[i] + h * k3[i];
    if (rhs(tmp, patterns_at(wr, t + h, end), held, p, wr, k4, arg, res, iw, w)) return 1;
    for (i = 0; i < NA; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    swap = start;
    start = end;
    end = swap;
  }
  for (i = 0; i < NA; ++i)
    if (!isfinite(x[i])) return 2;
  t = t0 + steps * h;
  wearer_inputs(wr, patterns_at(wr, t, start), x, u, extra);
  for (i = 0; i < SZ_ARG; ++i) arg[i] = 0;
  for (i = 0; i < SZ_RES; ++i) res[i] = 0;
  arg[0] = x; arg[1] = u; arg[2] = held; arg[3] = p; res[0] = y;
  if (${outputs}(arg, res, iw, w, 0)) return 1;
  u_out[0] = u[0]; u_out[1] = u[1]; u_out[2] = u[2];
  for (i = 0; i < 4; ++i) u_out[3 + i] = extra[i];
  return 0;
}
