/* The native plant FMU's truth field from its resources/ (see ah_field_file.h). */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ah_field_file.h"

static const char MAGIC[8] = {'A', 'H', 'F', 'I', 'E', 'L', 'D', '1'};
enum { N_INTS = 8, N_DOUBLES = 6, HEAD = 8 + 4 * N_INTS + 8 * N_DOUBLES };
/* Bounds on the counts (a 1e7-face mesh is far beyond any shape model), so no size overflows. */
#define MAX_COUNT 30000000

#define FAIL(...) do { snprintf(msg, n, __VA_ARGS__); free(buf); return -1; } while (0)

int ah_field_read(const char *path, AhField *f, void **data, char *msg, size_t n)
{
    unsigned char *buf = NULL;
    FILE *fp = fopen(path, "rb");
    if (fp == NULL) {
        snprintf(msg, n, "%s: cannot open it (%s)", path, strerror(errno));
        return -1;
    }
    long size = -1;
    if (fseek(fp, 0, SEEK_END) == 0) size = ftell(fp);
    if (size < 0 || fseek(fp, 0, SEEK_SET) != 0) {
        fclose(fp);
        snprintf(msg, n, "%s: cannot read it (%s)", path, strerror(errno));
        return -1;
    }
    buf = malloc(size > 0 ? (size_t)size : 1);
    size_t got = buf ? fread(buf, 1, (size_t)size, fp) : 0;
    fclose(fp);
    if (buf == NULL) FAIL("%s: out of memory for %ld bytes", path, size);
    if (got != (size_t)size) FAIL("%s: read %zu of its %ld bytes", path, got, size);
    if ((size_t)size < HEAD || memcmp(buf, MAGIC, 8) != 0) FAIL("%s: not a field file (no AHFIELD1 header)", path);
    int32_t c[N_INTS];
    double d[N_DOUBLES];
    memcpy(c, buf + 8, sizeof c);
    memcpy(d, buf + 8 + sizeof c, sizeof d);
    int kind = c[0], pmi = c[1], degree = c[2], nv = c[3], nf = c[4], ne = c[5], n3 = c[6], n4 = c[7];
    if (kind != AH_GRAVITY_HARMONICS && kind != AH_GRAVITY_ELLIPSOID && kind != AH_GRAVITY_POLYHEDRON)
        FAIL("%s: the field kind %d is none of 1 (harmonics), 2 (ellipsoid), 3 (polyhedron)", path, kind);
    if (pmi != 0 && pmi != 1) FAIL("%s: the inertia-term flag is %d, not 0 or 1", path, pmi);
    for (int i = 2; i < N_INTS; i++)
        if (c[i] < 0 || c[i] > MAX_COUNT) FAIL("%s: a count (%d) is out of 0..%d", path, c[i], MAX_COUNT);
    long want3 = 0, want4 = 0;
    if (kind == AH_GRAVITY_HARMONICS) {
        if (degree > AH_HARMONICS_MAX_DEGREE) FAIL("%s: degree %d > %d", path, degree, AH_HARMONICS_MAX_DEGREE);
        want3 = 20L * (degree + 4) * (degree + 5);
        want4 = 15L * (degree + 5) * (degree + 6);
    }
    if (n3 != want3 || n4 != want4) FAIL("%s: %d and %d derivative rows, the degree needs %ld and %ld", path, n3, n4,
                                         want3, want4);
    if (kind == AH_GRAVITY_POLYHEDRON ? (nv < 4 || nf < 4 || 2L * ne != 3L * nf) : (nv || nf || ne))
        FAIL("%s: %d vertices, %d faces, %d edges are no %s", path, nv, nf, ne,
             kind == AH_GRAVITY_POLYHEDRON ? "closed triangle mesh" : "field of this kind's data");
    size_t nd = (size_t)n3 + (size_t)n4 + 3 * (size_t)nv + (size_t)ne * (1 + 13 + 9 + 9) + 13 * (size_t)nf;
    size_t ni = 3 * (size_t)nf + 2 * (size_t)ne;
    size_t want = HEAD + 8 * nd + 4 * ni;
    if ((size_t)size != want) FAIL("%s: %ld bytes, its counts make %zu", path, size, want);
    double mu = d[0], *axes = &d[1], radius = d[4], volume = d[5];
    for (int i = 0; i < N_DOUBLES; i++) if (!isfinite(d[i])) FAIL("%s: a header number is not finite", path);
    if (!(mu > 0.0)) FAIL("%s: mu must be > 0, got %g", path, mu);
    if (kind == AH_GRAVITY_ELLIPSOID && !(axes[0] > 0.0 && axes[1] > 0.0 && axes[2] > 0.0))
        FAIL("%s: the semi-axes must be > 0", path);
    if (kind == AH_GRAVITY_HARMONICS && !(radius > 0.0)) FAIL("%s: the reference radius must be > 0", path);
    if (kind == AH_GRAVITY_POLYHEDRON && !(volume > 0.0)) FAIL("%s: the volume must be > 0", path);
    /* the payload: aligned (malloc) copies of the arrays, doubles first */
    size_t payload = want - HEAD;
    unsigned char *block = malloc(payload > 0 ? payload : 1);
    if (block == NULL) FAIL("%s: out of memory for %zu bytes", path, payload);
    memcpy(block, buf + HEAD, payload);
    free(buf);
    buf = NULL;
    double *x = (double *)(void *)block;
    for (size_t i = 0; i < nd; i++) {
        if (!isfinite(x[i])) {
            free(block);
            snprintf(msg, n, "%s: array number %zu is not finite", path, i);
            return -1;
        }
    }
    int32_t *idx = (int32_t *)(void *)(block + 8 * nd);
    for (size_t i = 0; i < ni; i++) {
        if (idx[i] < 0 || idx[i] >= nv) {
            free(block);
            snprintf(msg, n, "%s: vertex index %ld is out of 0..%d", path, (long)idx[i], nv - 1);
            return -1;
        }
    }
    AhField g;
    memset(&g, 0, sizeof g);
    g.kind = kind;
    g.point_mass_inertia = pmi;
    g.mu = mu;
    memcpy(g.semi_axes, axes, sizeof g.semi_axes);
    g.degree = degree;
    g.radius = radius;
    g.nv = nv;
    g.nf = nf;
    g.ne = ne;
    g.volume = volume;
    const double *p = x;
    g.rows3 = n3 ? p : NULL; p += n3;
    g.rows4 = n4 ? p : NULL; p += n4;
    g.vertices = p; p += 3 * (size_t)nv;
    g.edge_length = p; p += ne;
    g.edge_rows = p; p += 13 * (size_t)ne;
    g.face_rows = p; p += 13 * (size_t)nf;
    g.edge_dyads = p; p += 9 * (size_t)ne;
    g.face_dyad_difference = p;
    g.faces = (const int *)idx;
    g.edge_ends = (const int *)(idx + 3 * (size_t)nf);
    *f = g;
    *data = block;
    return 0;
}

static int hex(int ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

int ah_resource_folder(const char *location, int uri, char *out, size_t n)
{
    if (location == NULL || n < 2) return -1;
    const char *s = location;
    size_t k = 0;
    if (uri) {
        if (strncmp(s, "file:", 5) != 0) return -1;
        s += 5;
        if (strncmp(s, "///", 3) == 0) s += 2;          /* file:///x: an empty authority */
        else if (strncmp(s, "//localhost/", 12) == 0) s += 11;
        else if (strncmp(s, "//", 2) == 0) return -1;   /* a remote host */
#ifdef _WIN32
        if (s[0] == '/' && s[1] && s[2] == ':') s++;    /* /C:/x */
#endif
    }
    for (; *s; s++) {
        int ch = (unsigned char)*s;
        if (uri && ch == '%') {
            int hi = hex(s[1]), lo = hi >= 0 ? hex(s[2]) : -1;
            if (lo < 0) return -1;
            ch = 16 * hi + lo;
            s += 2;
        }
        if (k + 2 >= n) return -1;
        out[k++] = (char)ch;
    }
    if (k == 0) return -1;
    if (out[k - 1] != '/' && out[k - 1] != '\\') out[k++] = '/';
    out[k] = 0;
    return 0;
}
