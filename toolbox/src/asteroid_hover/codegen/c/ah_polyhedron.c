/* The constant-density polyhedron's field (Werner & Scheeres 1997) and its third derivatives: the
 * loop over the mesh's vertices, faces and edges.  The one hand-written equation kernel of the
 * project, the twin of core.gravity.polyhedron.Polyhedron._at (its docstring has the formulas;
 * tests/test_field_kernels.py holds the two together), over the arrays of PolyhedronArrays. */
#include <math.h>
#include <stdlib.h>

#include "ah_field.h"

int ah_polyhedron_field(const AhField *f, const double p[3], double out[20])
{
    const int nv = f->nv;
    double *r = malloc((size_t)nv * 4 * sizeof *r);   /* the vertices from the point (3) and their distance */
    if (r == NULL) return -1;
    double *dist = r + 3 * (size_t)nv;
    for (int v = 0; v < nv; v++) {
        const double *q = f->vertices + 3 * v;
        double *rv = r + 3 * v;
        rv[0] = q[0] - p[0];
        rv[1] = q[1] - p[1];
        rv[2] = q[2] - p[2];
        dist[v] = sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]);
    }
    /* the faces' solid angles (Van Oosterom & Strackee) times their rows [F (9), F p (3), p.F.p] */
    double fw[13] = {0.0};
    for (int k = 0; k < f->nf; k++) {
        const int *fv = f->faces + 3 * k;
        const double *r1 = r + 3 * fv[0], *r2 = r + 3 * fv[1], *r3 = r + 3 * fv[2];
        const double d1 = dist[fv[0]], d2 = dist[fv[1]], d3 = dist[fv[2]];
        const double num = r1[0] * (r2[1] * r3[2] - r2[2] * r3[1]) + r1[1] * (r2[2] * r3[0] - r2[0] * r3[2])
                           + r1[2] * (r2[0] * r3[1] - r2[1] * r3[0]);
        const double den = d1 * d2 * d3 + d1 * (r2[0] * r3[0] + r2[1] * r3[1] + r2[2] * r3[2])
                           + d2 * (r3[0] * r1[0] + r3[1] * r1[1] + r3[2] * r1[2])
                           + d3 * (r1[0] * r2[0] + r1[1] * r2[1] + r1[2] * r2[2]);
        const double omega = 2.0 * atan2(num, den);
        const double *row = f->face_rows + 13 * (size_t)k;
        for (int i = 0; i < 13; i++) fw[i] += omega * row[i];
    }
    /* the edges' L_e times their rows [E (9), E p (3), p.E.p]; the third derivatives from dL_e/dr and
     * the Biot-Savart vector w_e (into the ten components i <= j <= k: E_ij dL_k - (F_A - F_B)_ij w_k) */
    static const int I[10] = {0, 0, 0, 0, 0, 0, 1, 1, 1, 2}, J[10] = {0, 0, 0, 1, 1, 2, 1, 1, 2, 2},
                     K[10] = {0, 1, 2, 1, 2, 2, 1, 2, 2, 2};
    double eL[13] = {0.0}, T[10] = {0.0};
    for (int e = 0; e < f->ne; e++) {
        const int a = f->edge_ends[2 * e], b = f->edge_ends[2 * e + 1];
        const double *ra = r + 3 * a, *rb = r + 3 * b;
        const double da = dist[a], db = dist[b], len = f->edge_length[e], s = da + db;
        const double L = log((s + len) / (s - len));
        const double *row = f->edge_rows + 13 * (size_t)e;
        for (int i = 0; i < 13; i++) eL[i] += L * row[i];
        const double c = 2.0 * len / (s * s - len * len);
        const double dL[3] = {c * (ra[0] / da + rb[0] / db), c * (ra[1] / da + rb[1] / db),
                              c * (ra[2] / da + rb[2] / db)};
        const double cw = (da + db) / (da * db * (da * db + ra[0] * rb[0] + ra[1] * rb[1] + ra[2] * rb[2]));
        const double w[3] = {(ra[1] * rb[2] - ra[2] * rb[1]) * cw, (ra[2] * rb[0] - ra[0] * rb[2]) * cw,
                             (ra[0] * rb[1] - ra[1] * rb[0]) * cw};
        const double *E = f->edge_dyads + 9 * (size_t)e, *D = f->face_dyad_difference + 9 * (size_t)e;
        for (int n = 0; n < 10; n++) T[n] += E[3 * I[n] + J[n]] * dL[K[n]] - D[3 * I[n] + J[n]] * w[K[n]];
    }
    free(r);
    /* with r_e = p_e - r: sum r_e.D.r_e w = sum p.D.p w - 2 r.(sum D p w) + r.(sum D w) r (the rows' parts) */
    const double Gr = f->mu / f->volume;
    double HEp[3], HFp[3];
    for (int i = 0; i < 3; i++) {
        HEp[i] = eL[3 * i] * p[0] + eL[3 * i + 1] * p[1] + eL[3 * i + 2] * p[2];
        HFp[i] = fw[3 * i] * p[0] + fw[3 * i + 1] * p[1] + fw[3 * i + 2] * p[2];
    }
    const double pE = p[0] * eL[9] + p[1] * eL[10] + p[2] * eL[11], pF = p[0] * fw[9] + p[1] * fw[10] + p[2] * fw[11];
    const double pHEp = p[0] * HEp[0] + p[1] * HEp[1] + p[2] * HEp[2], pHFp = p[0] * HFp[0] + p[1] * HFp[1] + p[2] * HFp[2];
    out[0] = 0.5 * Gr * ((eL[12] - 2.0 * pE + pHEp) - (fw[12] - 2.0 * pF + pHFp));
    for (int i = 0; i < 3; i++) out[1 + i] = -Gr * ((eL[9 + i] - HEp[i]) - (fw[9 + i] - HFp[i]));
    static const int H[6] = {0, 1, 2, 4, 5, 8};   /* xx, xy, xz, yy, yz, zz of the row-major 3 x 3 */
    for (int n = 0; n < 6; n++) out[4 + n] = Gr * (eL[H[n]] - fw[H[n]]);
    for (int n = 0; n < 10; n++) out[10 + n] = Gr * T[n];
    return 0;
}
