${header}/* The algorithm, its inputs and outputs, the return codes and an example: see knee_controller.h. */
#include "knee_controller.h"

#include <stddef.h>
#include <stdint.h>

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && (__FINITE_MATH_ONLY__ != 0))
#error "knee_controller.c must not be compiled with -ffast-math or -ffinite-math-only (they assume no NaN or Inf)"
#endif

/* Finite-ness from the IEEE exponent bits: no flag can fold this away (the C library macro can be). */
static bool psym_knee_isfinite(psym_knee_real x) {
#ifdef PSYM_KNEE_DOUBLE
    union { double value; uint64_t bits; } u;
    u.value = x;
    return (u.bits & UINT64_C(0x7FF0000000000000)) != UINT64_C(0x7FF0000000000000);
#else
    union { float value; uint32_t bits; } u;
    u.value = x;
    return (u.bits & UINT32_C(0x7F800000)) != UINT32_C(0x7F800000);
#endif
}

static int psym_knee_fail_safe(psym_knee_state *state, psym_knee_output *out) {
    state->fault = true;
    out->torque = PSYM_KNEE_REAL(0.0);
    out->voltage = PSYM_KNEE_REAL(0.0);
    out->saturated = true;
    out->fault = true;
    return PSYM_KNEE_STEP_FAULT;
}

void psym_knee_default_config(psym_knee_config *cfg, int mode) {
    if (cfg != NULL) {
        cfg->mode = mode;
${default_assignments}
    }
}

int psym_knee_check_config(const psym_knee_config *cfg) {
    if (cfg == NULL) {
        return PSYM_KNEE_E_NULL;
    }
${config_checks}
    return PSYM_KNEE_CONFIG_OK;
}

int psym_knee_init(psym_knee_state *state, const psym_knee_config *cfg) {
    int code = psym_knee_check_config(cfg);
    int i;
    if (state == NULL) {
        return PSYM_KNEE_E_NULL;
    }
    for (i = 0; i < PSYM_KNEE_MEMORY; ++i) {
        state->memory[i] = PSYM_KNEE_REAL(0.0);
    }
    state->fault = (code != PSYM_KNEE_CONFIG_OK);
    return code;
}

int psym_knee_step(psym_knee_state *state, const psym_knee_config *cfg,
                   psym_knee_real phi_ref, psym_knee_real phi, psym_knee_real phidot, psym_knee_real tau_ff,
                   psym_knee_output *out) {
${declarations}
    if ((state == NULL) || (out == NULL)) {
        if (out != NULL) {
            out->torque = PSYM_KNEE_REAL(0.0);
            out->voltage = PSYM_KNEE_REAL(0.0);
            out->saturated = true;
            out->fault = true;
        }
        return PSYM_KNEE_STEP_FAULT;
    }
    if (state->fault || (cfg == NULL)) {
        return psym_knee_fail_safe(state, out);
    }
${body}
}
