${header}/*
 * Phase-aware semi-active knee controller for walking, on what a knee can sense: its flexion angle and
 * rate (an encoder) and the pylon's axial load (a load cell). A state machine switches the MR damper's
 * resistance by gait phase, as microprocessor knees do; a fail-safe checks the configuration, the
 * memory, every input and the output, and on any failure latches a fault and holds the configured safe
 * voltage. The step is printed from the same description as the Python controller
 * (prosthesis_sym.control.walk.walk_step_program); the default configuration is the controller of the
 * default walking subject (body weight ${body_weight} N, v_max = ${v_max} V, safe voltage ${safe_voltage} V).
 *
 * Sample time: Ts = ${sample_time} s (call psym_walk_step once every Ts).
 * Precision: float by default (the Cortex-M4F's FPU is single precision); compile with
 * -DPSYM_WALK_DOUBLE for double.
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
 *   1. fill a psym_walk_config (psym_walk_default_config, then change what differs: body_weight is the
 *      wearer's weight, v_max the damper's);
 *   2. call psym_walk_init (it starts in ${initial_state}, a walk begins just before heel strike)
 *      and check its result: anything but PSYM_WALK_CONFIG_OK means the configuration is refused and
 *      every step fails safe;
 *   3. every Ts call psym_walk_step and set the coil to out.voltage. On PSYM_WALK_STEP_FAULT the output
 *      is the safe voltage (0 V if the configured one is not finite or outside [0, v_max]) and stays so,
 *      whatever the inputs, until psym_walk_init re-arms the controller (after the cause is cleared).
 *
 * Inputs of psym_walk_step, per sample [units]:
 *   phi     knee flexion [rad], inside [phi_min, phi_max]
 *   phidot  knee flexion rate [rad/s], inside [-phidot_max, phidot_max]
 *   load    the pylon's axial load [N], compression positive, inside +-${load_limit} body_weight
 * Outputs (psym_walk_output):
 *   voltage  coil voltage [V], inside [0, v_max]
 *   state    the gait state in force (PSYM_WALK_STANCE_FLEXION ... PSYM_WALK_SWING_EXTENSION); after a
 *            fault the state the memory holds, -1 if it holds none
 *   fault    true once the step failed safe (latched)
 *
 * Return codes:
 *   psym_walk_check_config, psym_walk_init:
${config_codes}
 *   psym_walk_step:
 *     PSYM_WALK_STEP_OK     0  voltage computed and checked
 *     PSYM_WALK_STEP_FAULT  1  fail-safe output (the safe voltage), fault latched: a NULL pointer, a
 *                              refused configuration, a memory that is not a known state and a 0/1 load
 *                              latch, an input outside its range (NaN and infinities included), a voltage
 *                              that was not finite or outside [0, v_max], or a fault latched before
 *
 * States and their voltages (W = body_weight):
 *   stance flexion    v_stance_flexion (the body's weight flexes the knee: resist)
 *   stance extension  v_stance_extension
 *   pre-swing         v_preswing (the knee flexes freely for toe-off)
 *   swing flexion     v_max clip((phi - swing_brake_start) / (swing_brake_full - swing_brake_start), 0, 1)
 *                     (default ${brake})
 *   swing extension   v_terminal clip((terminal_start - phi) / terminal_start, 0, 1) (default ${terminal})
 * Transitions, once per sample:
 *   stance flexion -> stance extension   phidot < -rate_threshold
 *   stance (either) -> pre-swing         load < unload_fraction W after load > load_fraction W this stance
 *   pre-swing -> swing flexion           load <= contact_fraction W (toe-off)
 *   pre-swing -> stance flexion          load > load_fraction W (the weight came back)
 *   swing flexion -> swing extension     phidot < 0
 *   swing (either) -> stance flexion     load > contact_fraction W (heel strike)
 *
 * Example:
 *   psym_walk_config cfg; psym_walk_state st; psym_walk_output out;
 *   psym_walk_default_config(&cfg);
 *   cfg.body_weight = mass * 9.81f;
 *   if (psym_walk_init(&st, &cfg) != PSYM_WALK_CONFIG_OK) { handle the refused config }
 *   every Ts:
 *       (void)psym_walk_step(&st, &cfg, phi, phidot, load, &out);
 *       set the coil to out.voltage;      (out.fault: the safe voltage; re-arm with psym_walk_init)
 */
#ifndef PSYM_WALK_CONTROLLER_H
#define PSYM_WALK_CONTROLLER_H

#include <stdbool.h>

#ifdef PSYM_WALK_DOUBLE
typedef double psym_walk_real;
#define PSYM_WALK_REAL(x) ((double)(x))
#else
typedef float psym_walk_real;
#define PSYM_WALK_REAL(x) ((float)(x))
#endif

#define PSYM_WALK_STATES ${states} /* gait states, codes 0 to PSYM_WALK_STATES - 1 */
${state_defines}
#define PSYM_WALK_MEMORY ${memory_size} /* memory entries: the gait state's code, the stance's load latch (0 or 1) */
#define PSYM_WALK_TS PSYM_WALK_REAL(${sample_time}) /* [s] sample time */

${code_defines}
#define PSYM_WALK_STEP_OK 0
#define PSYM_WALK_STEP_FAULT 1

typedef struct {
${config_fields}
} psym_walk_config;

typedef struct {
    psym_walk_real memory[PSYM_WALK_MEMORY]; /* the gait state's code, the load latch */
    bool fault;                              /* latched: the step failed safe */
} psym_walk_state;

typedef struct {
    psym_walk_real voltage; /* [V] coil voltage in [0, v_max] */
    int state;              /* the gait state in force, -1 after a fault with a corrupt memory */
    bool fault;             /* latched fault flag */
} psym_walk_output;

void psym_walk_default_config(psym_walk_config *cfg);
int psym_walk_check_config(const psym_walk_config *cfg);
int psym_walk_init(psym_walk_state *state, const psym_walk_config *cfg);
int psym_walk_step(psym_walk_state *state, const psym_walk_config *cfg,
                   psym_walk_real phi, psym_walk_real phidot, psym_walk_real load, psym_walk_output *out);

#endif /* PSYM_WALK_CONTROLLER_H */
