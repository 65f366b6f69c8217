/* Carlson's symmetric elliptic integrals R_F and R_D for real non-negative arguments, by the
 * duplication theorem (B. C. Carlson, "Numerical computation of real or complex elliptic
 * integrals", Numerical Algorithms 10, 1995, algorithms 1 and 4; DLMF 19.36.1-2).
 *
 * Hand-written, as a library function is: the iteration stops on a test of its own error, so it is
 * no fixed arithmetic expression the model's Python could be traced into (the Python twin is
 * scipy.special.elliprf / elliprd, the same algorithm; tests/test_field_kernels.py holds them
 * together to round-off).  The homogeneous ellipsoid's field (ah_ellipsoid_field, generated) calls
 * them with arguments a_i^2 + lambda > 0. */
#include <float.h>
#include <math.h>

#include "ah_field_equations.h"

/* Stop when 4^-n max |A_0 - x_i| < r_n |A_n| with the error bound of Carlson's series: the truncation
 * error is then below the double's precision (Carlson 1995, eqs 2.2 and 2.19). */
#define TOLERANCE (DBL_EPSILON / 2.0)

double ah_carlson_rf(double x, double y, double z)
{
    if (!(x >= 0.0 && y >= 0.0 && z >= 0.0) || (x + y == 0.0) || (y + z == 0.0) || (z + x == 0.0)) return NAN;
    double A = (x + y + z) / 3.0;
    const double A0 = A, x0 = x, y0 = y;
    double Q = fmax(fmax(fabs(A0 - x), fabs(A0 - y)), fabs(A0 - z)) / pow(3.0 * TOLERANCE, 1.0 / 6.0);
    double scale = 1.0;   /* 4^-n */
    for (int n = 0; n < 100 && Q * scale >= fabs(A); n++) {
        const double sx = sqrt(x), sy = sqrt(y), sz = sqrt(z);
        const double lam = sx * sy + sy * sz + sz * sx;
        A = 0.25 * (A + lam);
        x = 0.25 * (x + lam);
        y = 0.25 * (y + lam);
        z = 0.25 * (z + lam);
        scale *= 0.25;
    }
    const double X = (A0 - x0) * scale / A, Y = (A0 - y0) * scale / A, Z = -(X + Y);
    const double E2 = X * Y - Z * Z, E3 = X * Y * Z;
    return (1.0 - E2 / 10.0 + E3 / 14.0 + E2 * E2 / 24.0 - 3.0 * E2 * E3 / 44.0) / sqrt(A);
}

double ah_carlson_rd(double x, double y, double z)
{
    if (!(x >= 0.0 && y >= 0.0 && z > 0.0) || (x + y == 0.0)) return NAN;
    double A = (x + y + 3.0 * z) / 5.0;
    const double A0 = A, x0 = x, y0 = y;
    double Q = fmax(fmax(fabs(A0 - x), fabs(A0 - y)), fabs(A0 - z)) / pow(0.25 * TOLERANCE, 1.0 / 6.0);
    double scale = 1.0, sum = 0.0;
    for (int n = 0; n < 100 && Q * scale >= fabs(A); n++) {
        const double sx = sqrt(x), sy = sqrt(y), sz = sqrt(z);
        const double lam = sx * sy + sy * sz + sz * sx;
        sum += scale / (sz * (z + lam));
        A = 0.25 * (A + lam);
        x = 0.25 * (x + lam);
        y = 0.25 * (y + lam);
        z = 0.25 * (z + lam);
        scale *= 0.25;
    }
    const double X = (A0 - x0) * scale / A, Y = (A0 - y0) * scale / A, Z = -(X + Y) / 3.0;
    const double XY = X * Y, Z2 = Z * Z;
    const double E2 = XY - 6.0 * Z2, E3 = (3.0 * XY - 8.0 * Z2) * Z, E4 = 3.0 * (XY - Z2) * Z2, E5 = XY * Z2 * Z;
    const double series = 1.0 - 3.0 * E2 / 14.0 + E3 / 6.0 + 9.0 * E2 * E2 / 88.0 - 3.0 * E4 / 22.0
                          - 9.0 * E2 * E3 / 52.0 + 3.0 * E5 / 26.0;
    return scale * series / (A * sqrt(A)) + 3.0 * sum;
}
