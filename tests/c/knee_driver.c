/* Test driver of the generated knee controller (tests/knee_c.py): binary records on stdin, one result per record.
 *
 * Record in:  int32 op, int32 arg, double v[4]
 *   op 0: step with inputs v (converted to psym_knee_real by a cast, as a caller would)
 *   op 1: psym_knee_init
 *   op 2: set real config field number arg (struct order after mode) to v[0]
 *   op 3: set mode to arg
 *   op 4: set memory entry arg to v[0]
 * Result out: int32 code, int32 fault, int32 saturated, int32 pad, double torque, double voltage,
 *             double memory[PSYM_KNEE_MEMORY]
 * Build with -DREAL_FIELDS=<number of real config fields>. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "knee_controller.h"

struct record { int32_t op; int32_t arg; double v[4]; };

int main(int argc, char **argv) {
    psym_knee_config cfg;
    psym_knee_state st;
    psym_knee_output out;
    struct record r;
    psym_knee_real *fields;
    int mode = (argc > 1) ? argv[1][0] - '0' : PSYM_KNEE_MODE_SEMI_ACTIVE;
    psym_knee_default_config(&cfg, mode);
    fields = &cfg.phidot_max - (REAL_FIELDS - 1);
    (void)psym_knee_init(&st, &cfg);
    memset(&out, 0, sizeof out);
    while (fread(&r, sizeof r, 1, stdin) == 1) {
        int32_t head[4] = {0, 0, 0, 0};
        double tail[2 + PSYM_KNEE_MEMORY];
        int i;
        switch (r.op) {
        case 0:
            head[0] = psym_knee_step(&st, &cfg, (psym_knee_real)r.v[0], (psym_knee_real)r.v[1],
                                     (psym_knee_real)r.v[2], (psym_knee_real)r.v[3], &out);
            break;
        case 1: head[0] = psym_knee_init(&st, &cfg); break;
        case 2: fields[r.arg] = (psym_knee_real)r.v[0]; break;
        case 3: cfg.mode = r.arg; break;
        case 4: st.memory[r.arg] = (psym_knee_real)r.v[0]; break;
        default: return 3;
        }
        head[1] = st.fault;
        head[2] = out.saturated;
        tail[0] = (double)out.torque;
        tail[1] = (double)out.voltage;
        for (i = 0; i < PSYM_KNEE_MEMORY; ++i) {
            tail[2 + i] = (double)st.memory[i];
        }
        fwrite(head, sizeof head, 1, stdout);
        fwrite(tail, sizeof tail, 1, stdout);
        fflush(stdout);
    }
    return 0;
}
