${header}/* The algorithm, its inputs and outputs, the return codes and an example: see walk_controller.h. */
#include "walk_controller.h"

#include <stddef.h>
#include <stdint.h>

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && (__FINITE_MATH_ONLY__ != 0))
#error "walk_controller.c must not be compiled with -ffast-math or -ffinite-math-only (they assume no NaN or Inf)"
#endif

/* Finite-ness from the IEEE exponent bits: no flag can fold this away (the C library macro can be). */
static bool psym_walk_isfinite(psym_walk_real x) {
#ifdef PSYM_WALK_DOUBLE
    union { double value; uint64_t bits; } u;
    u.value = x;
    return (u.bits & UINT64_C(0x7FF0000000000000)) != UINT64_C(0x7FF0000000000000);
#else
    union { float value; uint32_t bits; } u;
    u.value = x;
    return (u.bits & UINT32_C(0x7F800000)) != UINT32_C(0x7F800000);
#endif
}

/* The voltage a fault holds: the configured safe voltage when it is itself valid (finite, inside [0, v_max],
 * v_max finite), else 0 V, the last resort (a configuration that cannot name a valid safe voltage cannot be
 * trusted with one). Never a computed value. */
static psym_walk_real psym_walk_safe_voltage(const psym_walk_config *cfg) {
    psym_walk_real v = PSYM_WALK_REAL(0.0);
    if (cfg != NULL) {
        if (psym_walk_isfinite(cfg->safe_voltage) && psym_walk_isfinite(cfg->v_max)
            && (cfg->safe_voltage >= PSYM_WALK_REAL(0.0)) && (cfg->safe_voltage <= cfg->v_max)) {
            v = cfg->safe_voltage;
        }
    }
    return v;
}

/* The gait state the memory holds, or -1 when it holds none (a corrupt memory). */
static int psym_walk_known_state(const psym_walk_state *state) {
    int code;
${known_state}
    return code;
}

static int psym_walk_fail_safe(const psym_walk_config *cfg, psym_walk_state *state, psym_walk_output *out) {
    state->fault = true;
    out->voltage = psym_walk_safe_voltage(cfg);
    out->state = psym_walk_known_state(state);
    out->fault = true;
    return PSYM_WALK_STEP_FAULT;
}

void psym_walk_default_config(psym_walk_config *cfg) {
    if (cfg != NULL) {
${default_assignments}
    }
}

int psym_walk_check_config(const psym_walk_config *cfg) {
    if (cfg == NULL) {
        return PSYM_WALK_E_NULL;
    }
${config_checks}
    return PSYM_WALK_CONFIG_OK;
}

int psym_walk_init(psym_walk_state *state, const psym_walk_config *cfg) {
    int code = psym_walk_check_config(cfg);
    if (state == NULL) {
        return PSYM_WALK_E_NULL;
    }
${initial_memory}
    state->fault = (code != PSYM_WALK_CONFIG_OK);
    return code;
}

int psym_walk_step(psym_walk_state *state, const psym_walk_config *cfg,
                   psym_walk_real phi, psym_walk_real phidot, psym_walk_real load, psym_walk_output *out) {
${declarations}
    if ((state == NULL) || (out == NULL)) {
        if (out != NULL) {
            out->voltage = psym_walk_safe_voltage(cfg);
            out->state = -1;
            out->fault = true;
        }
        return PSYM_WALK_STEP_FAULT;
    }
    if (state->fault || (cfg == NULL)) {
        return psym_walk_fail_safe(cfg, state, out);
    }
${body}
}
