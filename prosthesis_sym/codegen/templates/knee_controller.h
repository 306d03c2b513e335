${header}/*
 * Swing-phase knee controller of the MR-damped prosthesis: a discrete PI on the knee
 * flexion error with output saturation and anti-windup, and the semi-active voltage law
 * (inverse Bingham model of the modified Bouc-Wen damper). The same algorithm as
 * prosthesis_sym.control.knee.controller_step; the default configuration is the
 * controller of the default parameter set (prosthesis_sym.control.knee.controller_config).
 *
 * Sample time: Ts = ${sample_time_repr} s (call knee_controller_step once every Ts).
 * Precision: double; compile with -DKNEE_CONTROLLER_FLOAT for float.
 * No heap, no globals: the caller owns the config, state and output structs.
 *
 * Inputs of knee_controller_step, per sample [units]:
 *   phi_ref  reference knee flexion theta1 - theta2 [rad]
 *   phi      measured knee flexion theta1 - theta2 [rad] (positive: shank behind the thigh)
 *   phidot   measured knee flexion rate [rad/s]
 *   tau_ff   feedforward shank torque [N m] (inverse dynamics of the reference; 0 if none)
 * Outputs (knee_controller_output):
 *   torque     saturated torque demand on the shank tau2 [N m] (torque mode: the command)
 *   voltage    coil voltage in [0, v_max] [V] (semi-active mode; 0 in torque mode)
 *   saturated  1 if the integrator was held this sample (anti-windup)
 *   fault      1 once any input was NaN or infinite (latched): the output is then
 *              0 V and 0 N m (fail-safe: the damper stays passive) until knee_controller_init
 *
 * Law: e = phi - phi_ref; I' = I + Ki Ts e; tau = sat(tau_ff + Kp e + I', +-torque_limit);
 * semi-active: x = x_mid - a phi, xdot = -a phidot, F = -tau/a - k1 (x - x0);
 * v = 0 if F xdot <= 0 (the damper cannot give energy), else
 * v = (|F| - r (alpha_a z_sat + c0a |xdot|)) / (r (alpha_b z_sat + c0b |xdot|)) clipped to [0, v_max].
 * Anti-windup (conditional integration): I keeps its value when tau or v was clipped.
 *
 * Call sequence:
 *   knee_controller_config cfg; knee_controller_state st; knee_controller_output out;
 *   knee_controller_default_config(&cfg, KNEE_MODE_SEMI_ACTIVE);   (or fill cfg yourself)
 *   knee_controller_init(&st);                                      (at toe-off)
 *   every Ts: knee_controller_step(&st, &cfg, phi_ref, phi, phidot, tau_ff, &out);
 *             apply out.voltage (or out.torque in KNEE_MODE_TORQUE).
 * knee_controller_step returns 0, or 1 when the fault flag is set.
 */
#ifndef KNEE_CONTROLLER_H
#define KNEE_CONTROLLER_H

#ifdef KNEE_CONTROLLER_FLOAT
typedef float knee_real;
#define KNEE_REAL(x) ((float)(x))
#else
typedef double knee_real;
#define KNEE_REAL(x) (x)
#endif

#define KNEE_MODE_TORQUE 0
#define KNEE_MODE_SEMI_ACTIVE 1
#define KNEE_CONTROLLER_TS ${sample_time} /* [s] sample time of the default design */

typedef struct {
    int mode; /* KNEE_MODE_TORQUE or KNEE_MODE_SEMI_ACTIVE */
${config_fields}
} knee_controller_config;

typedef struct {
    knee_real integral; /* [N m] PI integrator */
    int fault;          /* latched: an input was NaN or infinite */
} knee_controller_state;

typedef struct {
    knee_real torque;  /* [N m] saturated torque demand on the shank */
    knee_real voltage; /* [V] coil voltage in [0, v_max] */
    int saturated;     /* integrator held this sample */
    int fault;         /* latched fault flag */
} knee_controller_output;

void knee_controller_default_config(knee_controller_config *cfg, int mode);
void knee_controller_init(knee_controller_state *state);
int knee_controller_step(knee_controller_state *state, const knee_controller_config *cfg,
                         knee_real phi_ref, knee_real phi, knee_real phidot, knee_real tau_ff,
                         knee_controller_output *out);

#endif /* KNEE_CONTROLLER_H */
