/* The truth gravity fields: dispatch, the harmonics' contraction, the fourth derivatives by
 * differences, the field points of the generated functions (ah_field.h).  No equation: the
 * formulas are the generated kernels of ah_field_equations.c and the data of the fields. */
#include <math.h>
#include <string.h>

#include "ah_field.h"

#define NS(n) (((n) + 1) * ((n) + 2) / 2)   /* the solid harmonics V_nm (m <= n) of degrees 0 .. n */

static void fill_nan(double *out, int n)
{
    for (int i = 0; i < n; i++) out[i] = NAN;
}

/* V_nm, W_nm of degrees 0 .. L at r (row by row: V[n (n + 1) / 2 + m]): the generated recursion. */
static void solid_harmonics(double radius, const double r[3], int L, double *V, double *W)
{
    double s[6], out[2 * (AH_HARMONICS_MAX_DEGREE + AH_HARMONICS_MAX_ORDER) + 2];
    ah_solid_harmonics_start(radius, r[0], r[1], r[2], s);
    V[0] = s[4];
    W[0] = s[5];
    for (int n = 1; n <= L; n++) {
        const int at = NS(n - 1), at1 = NS(n - 2), at2 = n > 1 ? NS(n - 3) : 0;
        ah_solid_harmonics_degree[n](s, V + at1, W + at1, V + at2, W + at2, out);
        memcpy(V + at, out, (size_t)(n + 1) * sizeof *out);
        memcpy(W + at, out + n + 1, (size_t)(n + 1) * sizeof *out);
    }
}

/* out[j] = rows[j] . [V, W] for j < n (rows: n x 2 NS(L)): core.gravity.harmonics.Harmonics._evaluate. */
static void contract(const double *rows, int n, int L, const double *V, const double *W, double *out)
{
    const int m = NS(L);
    for (int j = 0; j < n; j++) {
        const double *row = rows + (size_t)j * 2 * (size_t)m;
        double acc = 0.0;
        for (int c = 0; c < m; c++) acc += row[c] * V[c];
        for (int c = 0; c < m; c++) acc += row[m + c] * W[c];
        out[j] = acc;
    }
}

static int harmonics(const AhField *f, const double r[3], int order, double out[AH_FIELD_NC])
{
    double V[NS(AH_HARMONICS_MAX_DEGREE + AH_HARMONICS_MAX_ORDER)], W[NS(AH_HARMONICS_MAX_DEGREE + AH_HARMONICS_MAX_ORDER)];
    if (f->degree < 0 || f->degree > AH_HARMONICS_MAX_DEGREE) return -1;
    const int L = f->degree + (order > 3 ? 4 : 3);
    solid_harmonics(f->radius, r, L, V, W);
    contract(f->rows3, 20, f->degree + 3, V, W, out);
    if (order > 3) contract(f->rows4, AH_FIELD_NC - 20, f->degree + 4, V, W, out + 20);
    return 0;
}

static int third_order(const AhField *f, const double r[3], double out[20])
{
    switch (f->kind) {
    case AH_GRAVITY_ELLIPSOID: {
        const double a2[3] = {f->semi_axes[0] * f->semi_axes[0], f->semi_axes[1] * f->semi_axes[1],
                              f->semi_axes[2] * f->semi_axes[2]};
        ah_ellipsoid_field(f->mu, a2, r[0], r[1], r[2], out);
        return 0;
    }
    case AH_GRAVITY_POLYHEDRON:
        return ah_polyhedron_field(f, r, out);
    default:
        return -1;
    }
}

/* The component of a multi-index (its axes sorted), by its order k. */
static int component(const int *axes, int k)
{
    int sorted[4];
    memcpy(sorted, axes, (size_t)k * sizeof *axes);
    for (int i = 1; i < k; i++) {
        for (int j = i; j > 0 && sorted[j - 1] > sorted[j]; j--) {
            int t = sorted[j]; sorted[j] = sorted[j - 1]; sorted[j - 1] = t;
        }
    }
    for (int c = ah_field_order_start[k]; c < ah_field_order_start[k + 1]; c++) {
        if (memcmp(ah_field_axes[c], sorted, (size_t)k * sizeof *sorted) == 0) return c;
    }
    return -1;
}

/* The 15 fourth derivatives: the five-point central difference of the third ones (relative step
 * AH_FOURTH_STEP of |r|), each component the mean of its four ways (GravityField.fourth). */
static int fourth_by_differences(const AhField *f, const double r[3], double out[15])
{
    const double h = AH_FOURTH_STEP * sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    static const double S[4] = {-2.0, -1.0, 1.0, 2.0};
    double dT[3][10];
    for (int axis = 0; axis < 3; axis++) {
        double t[4][20];
        for (int k = 0; k < 4; k++) {
            double p[3] = {r[0], r[1], r[2]};
            p[axis] += S[k] * h;
            if (third_order(f, p, t[k]) != 0) return -1;
        }
        for (int c = 0; c < 10; c++)
            dT[axis][c] = (t[0][10 + c] - 8.0 * t[1][10 + c] + 8.0 * t[2][10 + c] - t[3][10 + c]) / (12.0 * h);
    }
    for (int c = ah_field_order_start[4]; c < ah_field_order_start[5]; c++) {
        const int *idx = ah_field_axes[c];
        double sum = 0.0;
        for (int j = 0; j < 4; j++) {   /* d/dx_idx[j] of the third derivative over the other three */
            int rest[3], n = 0;
            for (int i = 0; i < 4; i++) if (i != j) rest[n++] = idx[i];
            sum += dT[idx[j]][component(rest, 3) - ah_field_order_start[3]];
        }
        out[c - ah_field_order_start[4]] = sum / 4.0;
    }
    return 0;
}

int ah_field_derivatives(const AhField *f, const double r[3], int order, double out[AH_FIELD_NC])
{
    int status;
    fill_nan(out, AH_FIELD_NC);
    if (f->kind == AH_GRAVITY_HARMONICS) {
        status = harmonics(f, r, order, out);
    } else {
        status = third_order(f, r, out);
        if (status == 0 && order > 3) status = fourth_by_differences(f, r, out + 20);
    }
    if (status != 0) fill_nan(out, AH_FIELD_NC);
    return status;
}

int ah_field_point(const AhField *f, const double r[3], int order, double out[AH_POINT_SIZE])
{
    int status = ah_field_derivatives(f, r, order, out);
    if (f->point_mass_inertia) ah_point_mass_field(f->mu, r[0], r[1], r[2], out + AH_FIELD_NC);
    else memcpy(out + AH_FIELD_NC, out, AH_FIELD_NC * sizeof *out);
    return status;
}

int ah_field_points(const AhField *plant, const AhField *ctrl, int n, const AhFieldPoint *points, const double *r,
                    double *fd)
{
    int status = 0;
    for (int p = 0; p < n; p++) {
        const AhField *f = points[p].model == 0 ? plant : ctrl;
        if (f == NULL) {
            fill_nan(fd + (size_t)p * AH_POINT_SIZE, AH_POINT_SIZE);
            status = -1;
        } else if (ah_field_point(f, r + 3 * p, points[p].order, fd + (size_t)p * AH_POINT_SIZE) != 0) {
            status = -1;
        }
    }
    return status;
}

/* A generated function FN of ah_field_equations.h in the field f: its points' coordinates
 * (FN_where), their data, then FN itself with the data after its arguments. */
#define IN_FIELD(FN, NP, ...)                                                    \
    do {                                                                         \
        double r_[3 * (NP)], fd_[AH_POINT_SIZE * (NP)];                          \
        FN##_where(__VA_ARGS__, r_);                                             \
        status = ah_field_points(f, f, (NP), FN##_points, r_, fd_);              \
        FN(__VA_ARGS__, fd_, out);                                               \
    } while (0)

/* The same for a function returning its one value. */
#define IN_FIELD_SCALAR(FN, NP, ...)                                             \
    do {                                                                         \
        double r_[3 * (NP)], fd_[AH_POINT_SIZE * (NP)];                          \
        FN##_where(__VA_ARGS__, r_);                                             \
        ah_field_points(f, f, (NP), FN##_points, r_, fd_);                       \
        value = FN(__VA_ARGS__, fd_);                                            \
    } while (0)

int ah_in_field_rhs(const AhField *f, const double k[AH_NK], const double z[18], const double u[6], double out[18])
{
    int status;
    IN_FIELD(ah_field_rhs, AH_FIELD_RHS_NP, k, z, u);
    return status;
}

int ah_in_field_rhs_jacobian(const AhField *f, const double k[AH_NK], const double z[18], const double u[6],
                             double out[18 * 18])
{
    int status;
    IN_FIELD(ah_field_rhs_jacobian, AH_FIELD_RHS_JACOBIAN_NP, k, z, u);
    return status;
}

int ah_in_field_plant_outputs(const AhField *f, const double k[AH_NK], const double z_e[18], const double z[18],
                              double out[10])
{
    int status;
    IN_FIELD(ah_field_plant_outputs, AH_FIELD_PLANT_OUTPUTS_NP, k, z_e, z);
    return status;
}

int ah_in_field_plant_outputs_jacobian(const AhField *f, const double k[AH_NK], const double z_e[18],
                                       const double z[18], double out[10 * 18])
{
    int status;
    IN_FIELD(ah_field_plant_outputs_jacobian, AH_FIELD_PLANT_OUTPUTS_JACOBIAN_NP, k, z_e, z);
    return status;
}

double ah_in_field_hamiltonian(const AhField *f, const double k[AH_NK], const double z[18])
{
    double value;
    IN_FIELD_SCALAR(ah_field_hamiltonian, AH_FIELD_HAMILTONIAN_NP, k, z);
    return value;
}

int ah_in_field_control_paper(const AhField *f, const double k[AH_NK], const double g[AH_NG], double t,
                              const double z[18], double out[6])
{
    int status;
    IN_FIELD(ah_field_control_paper, AH_FIELD_CONTROL_PAPER_NP, k, g, t, z);
    return status;
}

int ah_in_field_control_robust(const AhField *f, const double k[AH_NK], const double g[AH_NG], double t,
                               const double z[18], const double x[AH_N_ROBUST_STATES], double out[6])
{
    int status;
    IN_FIELD(ah_field_control_robust, AH_FIELD_CONTROL_ROBUST_NP, k, g, t, z, x);
    return status;
}

int ah_in_field_robust_state_rates(const AhField *f, const double k[AH_NK], const double g[AH_NG], double t,
                                   const double z[18], const double x[AH_N_ROBUST_STATES],
                                   double out[AH_N_ROBUST_STATES])
{
    int status;
    IN_FIELD(ah_field_robust_state_rates, AH_FIELD_ROBUST_STATE_RATES_NP, k, g, t, z, x);
    return status;
}

double ah_in_field_energy_error(const AhField *f, const double k[AH_NK], const double g[AH_NG], const double z[18])
{
    double value;
    IN_FIELD_SCALAR(ah_field_energy_error, AH_FIELD_ENERGY_ERROR_NP, k, g, z);
    return value;
}

int ah_in_field_control_paper_jacobian(const AhField *f, const double k[AH_NK], const double g[AH_NG], double t,
                                       const double s[18], double out[6 + 6 * 18])
{
    int status;
    IN_FIELD(ah_field_control_paper_jacobian, AH_FIELD_CONTROL_PAPER_JACOBIAN_NP, k, g, t, s);
    return status;
}

int ah_in_field_control_robust_jacobian(const AhField *f, const double k[AH_NK], const double g[AH_NG], double t,
                                        const double s[18], const double x[AH_N_ROBUST_STATES],
                                        double out[6 + 6 * 18 + 6 * AH_N_ROBUST_STATES])
{
    int status;
    IN_FIELD(ah_field_control_robust_jacobian, AH_FIELD_CONTROL_ROBUST_JACOBIAN_NP, k, g, t, s, x);
    return status;
}

int ah_in_field_robust_state_rates_jacobian(const AhField *f, const double k[AH_NK], const double g[AH_NG],
                                            const double s[18], const double x[AH_N_ROBUST_STATES],
                                            const double u[6],
                                            double out[AH_N_ROBUST_STATES * (1 + 18 + AH_N_ROBUST_STATES + 6)])
{
    int status;
    IN_FIELD(ah_field_robust_state_rates_jacobian, AH_FIELD_ROBUST_STATE_RATES_JACOBIAN_NP, k, g, s, x, u);
    return status;
}
