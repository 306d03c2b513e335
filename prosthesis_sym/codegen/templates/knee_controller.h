${header}/*
 * Swing-phase knee controller of the MR-damped prosthesis: a discrete ${law_kind} on the knee
 * flexion error with output saturation and clamping anti-windup, the semi-active voltage law
 * (inverse Bingham model of the modified Bouc-Wen damper), and a fail-safe that checks the
 * configuration, the state, every input and every output. The step is printed from the same
 * description as the Python controller (prosthesis_sym.control.knee.step_program); the default
 * configuration is the controller of the default parameter set.
 *
 * Sample time: Ts = ${sample_time_repr} s (call psym_knee_step once every Ts).
 * Precision: float by default (the Cortex-M4F's FPU is single precision; double is software
 * there, about 13 times the instructions per step); compile with -DPSYM_KNEE_DOUBLE for double.
 * No heap, no globals, no library calls: the caller owns the config, state and output structs.
 *
 * Build requirements:
 *   - C99 or later, IEEE 754 arithmetic, FLT_EVAL_METHOD 0 (every operation rounded to its type);
 *   - no contraction into fused multiply-add (-std=c99 does this with GCC; with -std=gnu99 add
 *     -ffp-contract=off), or results differ from the Python reference in the last bits;
 *   - not -ffast-math / -ffinite-math-only: the file refuses to compile (#error) under them.
 *     Finite-ness is tested on the IEEE bits in any case, so no flag folds the fail-safe away.
 *
 * What the caller must do:
 *   1. fill a psym_knee_config (psym_knee_default_config, then change what differs);
 *   2. call psym_knee_init at toe-off (or after a fault, to re-arm) and check its result:
 *      anything but PSYM_KNEE_CONFIG_OK means the config is refused and every step will fail safe;
 *   3. every Ts call psym_knee_step and apply out.voltage (semi-active mode) or out.torque
 *      (torque mode); on PSYM_KNEE_STEP_FAULT the outputs are 0 V and 0 N m (the damper is
 *      passive) and stay so until psym_knee_init.
 *
 * Inputs of psym_knee_step, per sample [units]:
 *   phi_ref  reference knee flexion theta1 - theta2 [rad], inside [phi_min, phi_max]
 *   phi      measured knee flexion theta1 - theta2 [rad], inside [phi_min, phi_max]
 *   phidot   measured knee flexion rate [rad/s], inside [-phidot_max, phidot_max]
 *   tau_ff   feedforward shank torque [N m] (inverse dynamics of the reference; 0 if none), finite
 * Outputs (psym_knee_output):
 *   torque     saturated torque demand on the shank tau2 [N m], inside [-torque_limit, torque_limit]
 *   voltage    coil voltage [V], inside [0, v_max] (semi-active mode; 0 in torque mode)
 *   saturated  true if the integrator was held this sample (anti-windup)
 *   fault      true once the step failed safe (latched)
 *
 * Return codes:
 *   psym_knee_check_config, psym_knee_init:
${config_codes}
 *   psym_knee_step:
 *     PSYM_KNEE_STEP_OK     0  outputs computed and checked
 *     PSYM_KNEE_STEP_FAULT  1  fail-safe output (0 V, 0 N m), fault latched: a NULL pointer, a refused
 *                              configuration, a non-finite memory, an input outside its range (NaN and
 *                              infinities included), an output or next memory that was not finite or
 *                              outside its range, or a fault latched before
 *
 * Law: e = phi - phi_ref; ${law_line}
 * tau = sat(command, +-torque_limit); semi-active: x = x_mid - a phi, xdot = -a phidot,
 * F = -tau/a - k1 (x - x0); v = 0 if F xdot <= 0 (the damper cannot give energy), else
 * v = (|F| - r (alpha_a z_sat + c0a |xdot|)) / (r (alpha_b z_sat + c0b |xdot|)) clipped to [0, v_max].
 * Anti-windup (clamping): the integrator is held only when the actuator is at a limit and
 * integrating would push further past it.
 *
 * Example:
 *   psym_knee_config cfg; psym_knee_state st; psym_knee_output out;
 *   psym_knee_default_config(&cfg, PSYM_KNEE_MODE_SEMI_ACTIVE);
 *   if (psym_knee_init(&st, &cfg) != PSYM_KNEE_CONFIG_OK) { handle the refused config }
 *   every Ts:
 *       (void)psym_knee_step(&st, &cfg, phi_ref, phi, phidot, tau_ff, &out);
 *       set the coil to out.voltage;      (out.fault: the damper is passive; re-arm with psym_knee_init)
 */
#ifndef PSYM_KNEE_CONTROLLER_H
#define PSYM_KNEE_CONTROLLER_H

#include <stdbool.h>

#ifdef PSYM_KNEE_DOUBLE
typedef double psym_knee_real;
#define PSYM_KNEE_REAL(x) ((double)(x))
#else
typedef float psym_knee_real;
#define PSYM_KNEE_REAL(x) ((float)(x))
#endif

#define PSYM_KNEE_MODE_TORQUE 0
#define PSYM_KNEE_MODE_SEMI_ACTIVE 1
#define PSYM_KNEE_MEMORY ${memory_size} /* entries of the law's memory: ${memory_doc} */
#define PSYM_KNEE_TS PSYM_KNEE_REAL(${sample_time}) /* [s] sample time of the default design */

${code_defines}
#define PSYM_KNEE_STEP_OK 0
#define PSYM_KNEE_STEP_FAULT 1

typedef struct {
    int mode; /* PSYM_KNEE_MODE_TORQUE or PSYM_KNEE_MODE_SEMI_ACTIVE */
${config_fields}
} psym_knee_config;

typedef struct {
    psym_knee_real memory[PSYM_KNEE_MEMORY]; /* the law's memory (memory[0]: the integrator [N m]) */
    bool fault;                              /* latched: the step failed safe */
} psym_knee_state;

typedef struct {
    psym_knee_real torque;  /* [N m] saturated torque demand on the shank */
    psym_knee_real voltage; /* [V] coil voltage in [0, v_max] */
    bool saturated;         /* integrator held this sample */
    bool fault;             /* latched fault flag */
} psym_knee_output;

void psym_knee_default_config(psym_knee_config *cfg, int mode);
int psym_knee_check_config(const psym_knee_config *cfg);
int psym_knee_init(psym_knee_state *state, const psym_knee_config *cfg);
int psym_knee_step(psym_knee_state *state, const psym_knee_config *cfg,
                   psym_knee_real phi_ref, psym_knee_real phi, psym_knee_real phidot, psym_knee_real tau_ff,
                   psym_knee_output *out);

#endif /* PSYM_KNEE_CONTROLLER_H */
