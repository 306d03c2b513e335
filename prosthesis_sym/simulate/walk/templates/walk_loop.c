/* walk_loop.c: the whole sampled walk in C, the loop of prosthesis_sym.simulate.walk.simulate_walk operation for
 * operation: at every sample of Ts the wearer's events (toe-off after a loaded stance, heel strike after the foot was
 * in the air, the wearer's clock reset and the body's forward path kept continuous there), the injected sensor
 * fault (the knee encoder reads NaN from the fault on), the knee's controller (the generated phase-aware
 * psym_walk_step of walk_controller.c, compiled in below, or a constant voltage), the record of the sample, the
 * end (all strides walked, the body fallen, the state no longer finite), then ${substeps_name} RK4 steps of the
 * loaded leg with the command held (walk_rk4.c's advance: this file follows it in one translation unit).
 * A template rendered by prosthesis_sym.runtime.fastcall (walk_loop.py); the model and the controller are the
 * verified generated sources, the setup's layout the offsets below (walk_loop.py's SETUP_FIELDS). */
#if ${double_controller} /* the controller in double, as the Python print's double; else the device's float */
#define PSYM_WALK_DOUBLE 1
#endif
#include "${controller}"

#define NSETUP ${nsetup}
${setup_offsets}
#define NCFG ${ncfg}
#define I_U ${i_u}
#define I_PHI ${i_phi}
#define I_RATE ${i_rate}
#define I_LOAD ${i_load}
#define I_GRF ${i_grf}
#define NU 7
/* the snapshot: x, the wearer, y, u, the controller (memory, fault), loaded, airborne, strikes, toe-offs, k */
#define SN_X 0
#define SN_WR (SN_X + NA)
#define SN_Y (SN_WR + W_SIZE)
#define SN_U (SN_Y + NY)
#define SN_CTL (SN_U + NU)
#define SN_FLAGS (SN_CTL + 3)
#define SN_SIZE (SN_FLAGS + 5)

#define KIND_PHASE_AWARE 0
#define KIND_CONSTANT 1
#define MODE_PLAIN 0
#define MODE_RECORD 1
#define MODE_RESUME 2

static void load_config(const double* c, psym_walk_config* cfg) {
${config_fields}
}

/* c0 + sum a_k cos(k w t) + b_k sin(k w t), as walk_reference._fourier evaluates it (cos and sin of (k w) t per
 * harmonic, the sum in the same order), so that the heel strike's path offset is the reference's to the bit. */
static double path_fourier(const double* c, int harmonics, double omega, double t) {
  double out = c[0];
  int k;
  for (k = 1; k <= harmonics; ++k) {
    double kw = k * omega;
    out = out + (c[2 * k - 1] * cos(kw * t) + c[2 * k] * sin(kw * t));
  }
  return out;
}

CASADI_SYMBOL_EXPORT int ${tag}_snapshot_size(void);
CASADI_SYMBOL_EXPORT int ${tag}_snapshot_size(void) { return SN_SIZE; }
CASADI_SYMBOL_EXPORT int ${tag}_setup_size(void);
CASADI_SYMBOL_EXPORT int ${tag}_setup_size(void) { return NSETUP; }
CASADI_SYMBOL_EXPORT int ${tag}_config_size(void);
CASADI_SYMBOL_EXPORT int ${tag}_config_size(void) { return NCFG; }

CASADI_SYMBOL_EXPORT int ${tag}_walk(const double* setup, const double* p, const double* wr0, const double* x0,
                                    const double* ccfg, long long mode, double* snapshot, double* states,
                                    double* outputs, double* inputs, double* command, double* voltage,
                                    long long* gait, double* quad, double* strikes, double* toes, long long* counts);

/* One walk (see the file's comment). setup: SETUP_FIELDS; p: the walk parameters; wr0: the wearer's array at the
 * start; x0: the state at the first heel strike (its knee actuator's state is set here, from the controller's first
 * output over S_START_RESISTANCE: the damper's filtered voltage, or the rotary coil's steady current); ccfg: the
 * controller's configuration (CONFIG_FIELDS; phase-aware only). Arrays of S_N_MAX samples: states (NX each), outputs
 * (NY), inputs (NU: tau_hip, force_x, force_y, support, other leg), command, voltage, gait (-1 without a gait state),
 * quad (W, R); strikes and toes hold S_STRIDES + 2 times each. mode MODE_RECORD: a walk without a fault that writes the
 * snapshot at heel strike S_FAULT_STRIDE, before that sample's controller step; MODE_RESUME: the walk from that
 * snapshot on with the fault, or without one for a NaN S_FAULT_AT (the arrays must hold the recorded walk's samples and
 * events before it). counts = (samples, heel strikes, toe-offs, fell, snapshot taken). Outside MODE_RECORD a finite
 * S_FAULT_AT injects the fault at heel strike S_FAULT_STRIDE, as simulate_walk's fault_at does. Returns 0, 1 (a
 * generated function failed) or 3 (the event arrays are full). */
CASADI_SYMBOL_EXPORT int ${tag}_walk(const double* setup, const double* p, const double* wr0, const double* x0,
                                    const double* ccfg, long long mode, double* snapshot, double* states,
                                    double* outputs, double* inputs, double* command, double* voltage,
                                    long long* gait, double* quad, double* strikes, double* toes, long long* counts) {
  double x[NA], wr[W_SIZE], y[NY], u[NU];
  double held[1];
  psym_walk_config cfg;
  psym_walk_state ctl;
  psym_walk_output out;
  const double Ts = setup[S_TS], h = setup[S_H], weight = setup[S_WEIGHT];
  const long long substeps = (long long)setup[S_SUBSTEPS], n_max = (long long)setup[S_N_MAX];
  const long long strides = (long long)setup[S_STRIDES], capacity = strides + 2;
  const long long fault_stride = (long long)setup[S_FAULT_STRIDE];
  const int kind = (int)setup[S_KIND];
  const double fault_at = setup[S_FAULT_AT], fallen_below = setup[S_FALLEN] * setup[S_HIP_HEIGHT];
  double fault_time = INFINITY;
  long long k = 0, n_strikes = 1, n_toes = 0;
  int loaded = 0, airborne = 0, fell = 0, resumed = 0, code, i;
  counts[4] = 0;
  load_config(ccfg, &cfg);
  (void)psym_walk_init(&ctl, &cfg); /* a refused configuration latches the fault: every step fails safe */
  if (mode == MODE_RESUME) {
    for (i = 0; i < NA; ++i) x[i] = snapshot[SN_X + i];
    for (i = 0; i < W_SIZE; ++i) wr[i] = snapshot[SN_WR + i];
    for (i = 0; i < NY; ++i) y[i] = snapshot[SN_Y + i];
    for (i = 0; i < NU; ++i) u[i] = snapshot[SN_U + i];
    ctl.memory[0] = (psym_walk_real)snapshot[SN_CTL];
    ctl.memory[1] = (psym_walk_real)snapshot[SN_CTL + 1];
    ctl.fault = snapshot[SN_CTL + 2] != 0.0;
    loaded = snapshot[SN_FLAGS] != 0.0;
    airborne = snapshot[SN_FLAGS + 1] != 0.0;
    n_strikes = (long long)snapshot[SN_FLAGS + 2];
    n_toes = (long long)snapshot[SN_FLAGS + 3];
    k = (long long)snapshot[SN_FLAGS + 4];
    resumed = 1; /* the snapshot's sample has had its events: the loop takes it up at the controller's step */
    /* the heel strike of the snapshot is the fault's stride: the fault begins fault_at % into it (none with a NaN
     * fault_at: the walk goes on from its snapshot) */
    if (!isnan(fault_at))
      fault_time = strikes[n_strikes - 1] + fault_at / 100.0 * (strikes[n_strikes - 1] - strikes[n_strikes - 2]);
  } else {
    double start = 0.0;
    for (i = 0; i < NA; ++i) x[i] = 0.0;
    for (i = 0; i < NX; ++i) x[i] = x0[i];
    for (i = 0; i < W_SIZE; ++i) wr[i] = wr0[i];
    if (kind == KIND_PHASE_AWARE) {
      psym_walk_state first = ctl; /* the coil's voltage at the start, the controller's own state untouched */
      (void)psym_walk_step(&first, &cfg, (psym_walk_real)0.0, (psym_walk_real)0.0, (psym_walk_real)0.0, &out);
      start = (double)out.voltage;
    } else {
      start = setup[S_VOLTAGE];
    }
#if NQ > 0
    x[I_U] = start / setup[S_START_RESISTANCE]; /* the filtered voltage (over 1), or the coil's steady current */
#else
    (void)start;
#endif
    held[0] = 0.0;
    code = ${advance}(0, h, 0.0, x, held, p, wr, y, u);
    if (code) return 1;
    strikes[0] = 0.0;
  }
  for (; k < n_max; ++k) {
    const double t = (double)k * Ts;
    const double grf = y[I_GRF] / weight;
    double cmd, volts, phi;
    long long state;
    if (resumed) {
      resumed = 0;
    } else if (!airborne) {
      loaded = loaded || grf > setup[S_LOADED];
      if (loaded && grf < setup[S_CONTACT_OFF]) {
        airborne = 1;
        loaded = 0;
        if (n_toes >= capacity) return 3;
        toes[n_toes++] = t;
      }
    } else if (grf > setup[S_CONTACT_ON]) {
      double phase, x_ref;
      airborne = 0;
      phase = (t - wr[W_T0]) / setup[S_STRIDE_TIME];
      if (phase > 1.0) phase = 1.0;
      x_ref = wr[W_X0] + setup[S_SPEED] * (t - wr[W_T0])
              + path_fourier(wr + W_PATH_X, HP, setup[S_OMEGA], phase * setup[S_STRIDE_TIME]);
      wr[W_X0] = x_ref - path_fourier(wr + W_PATH_X, HP, setup[S_OMEGA], 0.0);
      wr[W_T0] = t;
      if (n_strikes >= capacity) return 3;
      strikes[n_strikes++] = t;
      if (mode != MODE_RECORD && !isnan(fault_at) && n_strikes == fault_stride + 1) {
        fault_time = t + fault_at / 100.0 * (t - strikes[n_strikes - 2]);
      }
      if (mode == MODE_RECORD && n_strikes == fault_stride + 1) {
        for (i = 0; i < NA; ++i) snapshot[SN_X + i] = x[i];
        for (i = 0; i < W_SIZE; ++i) snapshot[SN_WR + i] = wr[i];
        for (i = 0; i < NY; ++i) snapshot[SN_Y + i] = y[i];
        for (i = 0; i < NU; ++i) snapshot[SN_U + i] = u[i];
        snapshot[SN_CTL] = (double)ctl.memory[0];
        snapshot[SN_CTL + 1] = (double)ctl.memory[1];
        snapshot[SN_CTL + 2] = ctl.fault ? 1.0 : 0.0;
        snapshot[SN_FLAGS] = loaded;
        snapshot[SN_FLAGS + 1] = airborne;
        snapshot[SN_FLAGS + 2] = (double)n_strikes;
        snapshot[SN_FLAGS + 3] = (double)n_toes;
        snapshot[SN_FLAGS + 4] = (double)k;
        counts[4] = 1;
      }
    }
    phi = t < fault_time ? y[I_PHI] : NAN;
    if (kind == KIND_PHASE_AWARE) {
      (void)psym_walk_step(&ctl, &cfg, (psym_walk_real)phi, (psym_walk_real)y[I_RATE], (psym_walk_real)y[I_LOAD],
                           &out);
      cmd = volts = (double)out.voltage;
      state = out.state;
    } else {
      cmd = volts = setup[S_VOLTAGE];
      state = -1;
    }
    for (i = 0; i < NX; ++i) states[k * NX + i] = x[i];
    for (i = 0; i < NY; ++i) outputs[k * NY + i] = y[i];
    for (i = 0; i < NU; ++i) inputs[k * NU + i] = u[i];
    command[k] = cmd;
    voltage[k] = volts;
    gait[k] = state;
#if NQ > 0
    quad[2 * k] = x[NX];
    quad[2 * k + 1] = x[NX + 1];
#else
    quad[2 * k] = quad[2 * k + 1] = 0.0;
#endif
    if (n_strikes > strides) break;
    if (x[I_HIP_Y] < fallen_below) {
      fell = 1;
      break;
    }
    if (t - wr[W_T0] > setup[S_STALLED]) break; /* no heel strike for STALLED strides: the walk has stopped */
    held[0] = cmd;
    code = ${advance}(substeps, h, t, x, held, p, wr, y, u);
    if (code == 2) { /* the state is no longer finite: the walk diverged, counted as a fall */
      fell = 1;
      break;
    }
    if (code) return 1;
  }
  counts[0] = k < n_max ? k + 1 : n_max;
  counts[1] = n_strikes;
  counts[2] = n_toes;
  counts[3] = fell;
  return 0;
}
