/* The closed loop's Jacobian: the generated pieces multiplied by the chain rule (no equations). */
#include <string.h>

#include "ah_closed_loop_jac.h"

enum { NX = AH_N_ROBUST_STATES, NZ = 18, NU = 6, NE = 2 };

int ah_closed_loop_size(int law)
{
    switch (law) {
    case AH_LAW_NONE: case AH_LAW_PAPER: case AH_LAW_DAMPING: return NZ + NE;
    case AH_LAW_ROBUST: return NZ + NE + NX;
    default: return -1;
    }
}

/* c (r x m) = a (r x q) b (q x m), all row-major; b NULL: the identity (q = m). */
static void matmul(const double *a, const double *b, int r, int q, int m, double *c)
{
    if (!b) { memcpy(c, a, sizeof(double) * (size_t)(r * m)); return; }
    for (int i = 0; i < r; i++) {
        for (int j = 0; j < m; j++) {
            double acc = 0.0;
            for (int l = 0; l < q; l++) acc += a[i * q + l] * b[l * m + j];
            c[i * m + j] = acc;
        }
    }
}

/* Rows row0.. of jac (n columns) += a (r x q) times the blocks du/dz (q x 18) and du/dx (q x NX). */
static void add_rows(double *jac, int n, int row0, const double *a, int r, int q, const double *dz,
                     const double *dx, int nx)
{
    for (int i = 0; i < r; i++) {
        double *row = jac + (row0 + i) * n;
        for (int l = 0; l < q; l++) {
            double w = a[i * q + l];
            if (w == 0.0) continue;
            for (int j = 0; j < NZ; j++) row[j] += w * dz[l * NZ + j];
            for (int j = 0; j < nx; j++) row[NZ + NE + j] += w * dx[l * nx + j];
        }
    }
}

int ah_closed_loop_jacobian(const double k_plant[AH_NK], const double k_ctrl[AH_NK], const double g[AH_NG], int law,
                            double t, const double *y, const double s[18], const double ds_dz[18 * 18],
                            const AhField *pf, const AhField *cf, double *jac)
{
    const int n = ah_closed_loop_size(law);
    if (n < 0) return -1;
    const int nx = n - NZ - NE;
    const double *z = y, *x = y + NZ + NE;
    if (!s) s = z;
    /* the law before the limits: u, du/ds, du/dx */
    double cj[NU + NU * NZ + NU * NX];
    switch (law) {
    case AH_LAW_PAPER:
        if (cf) ah_in_field_control_paper_jacobian(cf, k_ctrl, g, t, s, cj);
        else ah_control_paper_jacobian(k_ctrl, g, t, s, cj);
        break;
    case AH_LAW_DAMPING: ah_control_damping_jacobian(k_ctrl, g, t, s, cj); break;   /* sees no potential */
    case AH_LAW_ROBUST:
        if (cf) ah_in_field_control_robust_jacobian(cf, k_ctrl, g, t, s, x, cj);
        else ah_control_robust_jacobian(k_ctrl, g, t, s, x, cj);
        break;
    default: ah_control_none_jacobian(k_ctrl, g, t, s, cj); break;
    }
    double sat[NU + NU * NU], ks[NU * NZ], du_dz[NU * NZ], du_dx[NU * NX];
    ah_saturation_jacobian(g, cj, sat);
    const double *u = sat, *dsat = sat + NU;
    matmul(dsat, cj + NU, NU, NU, NZ, ks);            /* d sat(u)/ds */
    matmul(ks, ds_dz, NU, NZ, NZ, du_dz);             /* d u/dz: through the sensor */
    if (nx) matmul(dsat, cj + NU + NU * NZ, NU, NU, NX, du_dx);

    double a[NZ * NZ], b[NZ * NU], eff[NE + NE * NU];
    if (pf) ah_in_field_rhs_jacobian(pf, k_plant, z, u, a);
    else ah_rhs_jacobian(k_plant, z, u, a);
    ah_rhs_input_jacobian(k_plant, z, u, b);   /* u enters eq 9 apart from the field */
    ah_effort_jacobian(u, eff);
    memset(jac, 0, sizeof(double) * (size_t)(n * n));
    for (int i = 0; i < NZ; i++) memcpy(jac + i * n, a + i * NZ, sizeof(double) * NZ);
    add_rows(jac, n, 0, b, NZ, NU, du_dz, du_dx, nx);         /* plant: d f/du du/dy */
    add_rows(jac, n, NZ, eff + NE, NE, NU, du_dz, du_dx, nx); /* effort integrals */
    if (nx) {
        double xr[NX + NX * NZ + NX * NX + NX * NU], xs[NX * NZ];
        if (cf) ah_in_field_robust_state_rates_jacobian(cf, k_ctrl, g, s, x, u, xr);
        else ah_robust_state_rates_jacobian(k_ctrl, g, s, x, u, xr);
        matmul(xr + NX, ds_dz, NX, NZ, NZ, xs);
        for (int i = 0; i < NX; i++) {
            double *row = jac + (NZ + NE + i) * n;
            memcpy(row, xs + i * NZ, sizeof(double) * NZ);
            memcpy(row + NZ + NE, xr + NX + NX * NZ + i * NX, sizeof(double) * NX);
        }
        add_rows(jac, n, NZ + NE, xr + NX + NX * NZ + NX * NX, NX, NU, du_dz, du_dx, nx);
    }
    return n;
}
