${header}/* The algorithm, its inputs and outputs, and the call sequence: see knee_controller.h. */
#include "knee_controller.h"

#include <math.h>

#ifdef KNEE_CONTROLLER_FLOAT
#define KNEE_FABS(x) fabsf(x)
#else
#define KNEE_FABS(x) fabs(x)
#endif

void knee_controller_default_config(knee_controller_config *cfg, int mode) {
    cfg->mode = mode;
${default_assignments}
}

void knee_controller_init(knee_controller_state *state) {
    state->integral = KNEE_REAL(0.0);
    state->fault = 0;
}

/* Inverse damper model: the voltage for the shank torque tau; *clipped is set when the
   voltage had to be clipped to [0, v_max] or the demand was not dissipative. */
static knee_real knee_voltage(const knee_controller_config *cfg, knee_real tau, knee_real phi,
                              knee_real phidot, int *clipped) {
    knee_real x = cfg->x_mid - cfg->moment_arm * phi;
    knee_real xdot = -cfg->moment_arm * phidot;
    knee_real force = -tau / cfg->moment_arm - cfg->k1 * (x - cfg->x0);
    knee_real speed, passive, slope, v;
    if (force * xdot <= KNEE_REAL(0.0)) {
        *clipped = 1;
        return KNEE_REAL(0.0);
    }
    speed = KNEE_FABS(xdot);
    passive = cfg->ratio * (cfg->alpha_a * cfg->z_sat + cfg->c0a * speed);
    slope = cfg->ratio * (cfg->alpha_b * cfg->z_sat + cfg->c0b * speed);
    v = (KNEE_FABS(force) - passive) / slope;
    if (v <= KNEE_REAL(0.0)) {
        *clipped = 1;
        return KNEE_REAL(0.0);
    }
    if (v >= cfg->v_max) {
        *clipped = 1;
        return cfg->v_max;
    }
    *clipped = 0;
    return v;
}

int knee_controller_step(knee_controller_state *state, const knee_controller_config *cfg,
                         knee_real phi_ref, knee_real phi, knee_real phidot, knee_real tau_ff,
                         knee_controller_output *out) {
    knee_real error, candidate, torque, voltage = KNEE_REAL(0.0);
    int saturated = 0, clipped = 0;
    if (state->fault || !isfinite(phi_ref) || !isfinite(phi) || !isfinite(phidot) || !isfinite(tau_ff)) {
        state->fault = 1;
        out->torque = KNEE_REAL(0.0);
        out->voltage = KNEE_REAL(0.0);
        out->saturated = 1;
        out->fault = 1;
        return 1;
    }
    error = phi - phi_ref;
    candidate = state->integral + cfg->Ki * cfg->Ts * error;
    torque = tau_ff + cfg->Kp * error + candidate;
    if (torque > cfg->torque_limit) {
        torque = cfg->torque_limit;
        saturated = 1;
    } else if (torque < -cfg->torque_limit) {
        torque = -cfg->torque_limit;
        saturated = 1;
    }
    if (cfg->mode == KNEE_MODE_SEMI_ACTIVE) {
        voltage = knee_voltage(cfg, torque, phi, phidot, &clipped);
        saturated = saturated || clipped;
    }
    if (!saturated) {
        state->integral = candidate;
    }
    out->torque = torque;
    out->voltage = voltage;
    out->saturated = saturated;
    out->fault = 0;
    return 0;
}
