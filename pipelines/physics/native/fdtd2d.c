/* acgpr native CPU kernel: the 2-D TMz Yee update of pipelines/physics/solver_torch.py,
 * one trace per OpenMP task so that each trace's fields stay in the core's cache for the
 * whole time loop. Same per-node float32 arithmetic as the torch solver.
 *
 * One sweep over the rows per time step: row i gets its H update and H-PML, then its E
 * update (Debye part B of the previous step, then part A) and E-PML. That is the order of
 * the whole-grid passes (H, H-PML, E, E-PML, source, Debye B) node by node: H of row i
 * reads Ez of rows i and i+1 before either is updated, and E of row i reads the new H of
 * rows i-1 and i; Debye part B of step n and part A of step n+1 read the same Ez (nothing
 * writes Ez in between). The fields stream through the cache once per step, not three times.
 *
 * Only the nodes that matter are updated (``cone``): fields start at zero and the scheme moves
 * information at most one node (Manhattan) per time step, so before step n only the nodes
 * within n of the source can be non-zero, and a node further than n_iter - n from the receiver
 * cannot reach it before the last recorded sample. Each row is updated over the columns where
 * both diamonds (radii padded by CONE_PAD nodes) overlap; the receiver's samples are the same
 * bits as the whole-grid update's (docs/design.md section 3, "Light cone").
 *
 * The curl coefficients cbx = cb / dx and cby = cb / dy are formed from cb as float32 products
 * (the values pipelines.physics.grid.update_coefficients stores for the torch solver).
 *
 * Layouts (C order): node arrays ca, cb (M, nx+1, ny+1); zt (M, P, nx+1, ny+1);
 * pml (M, 4 sides [x0, xmax, y0, ymax], 2 parts [E, H], 4 coefficients [RA-1, RB, RE, RF], T)
 * with coefficients already in array-index order; src, rx (B, 2); src_values (B, n_iter);
 * out (B, 3, n_iter) for Ez, Hx, Hy at the receiver. threads: OpenMP threads (0 = the runtime's default).
 */
#include <stdlib.h>
#include <string.h>
#include <stdint.h>
#include <omp.h>
#ifdef __SSE__
#include <xmmintrin.h>
#endif

#define IDX(i, j) ((size_t)(i) * (size_t)(ny + 1) + (size_t)(j))
#define CONE_PAD 3
#define MAX(a, b) ((a) > (b) ? (a) : (b))
#define MIN(a, b) ((a) < (b) ? (a) : (b))

static void flush_denormals(void) {
#ifdef __SSE__
    _mm_setcsr(_mm_getcsr() | 0x8040); /* flush-to-zero and denormals-are-zero */
#endif
}

typedef struct {
    int nx, ny, P, T;
    const float *ca, *cb, *zt, *e0eqt2, *eqt, *pml;
    float dbx, dby, db, inv_dx, inv_dy;
    float *ez, *hx, *hy, *tz, *phirow;
    float *phx[2][2], *phy[2][2]; /* [side][0 = E, 1 = H] */
} Grid;

/* H update of row i over columns j0..j1 (node indices, inclusive): hx on all rows, hy on
 * rows < nx, then their share of the H-PML. */
static void h_row(const Grid *g, int i, int j0, int j1) {
    const int nx = g->nx, ny = g->ny, T = g->T;
    float *restrict hxr = g->hx + IDX(i, 0);
    const float *restrict ezr = g->ez + IDX(i, 0);
    const float dby = g->dby, dbx = g->dbx, db = g->db;
    const int jx = MIN(j1, ny - 1); /* hx and the x-slab columns end at ny - 1 */
    for (int j = j0; j <= jx; j++) hxr[j] -= dby * (ezr[j + 1] - ezr[j]);
    if (i < nx) {
        float *restrict hyr = g->hy + IDX(i, 0);
        const float *restrict ezn = g->ez + IDX(i + 1, 0);
        for (int j = j0; j <= j1; j++) hyr[j] += dbx * (ezn[j] - ezr[j]);
    }
    if (T == 0) return;
    /* x slabs: hy on rows 0..T-1 and nx-T..nx-1 */
    for (int s = 0; s < 2; s++) {
        int r = s == 0 ? i : i - (nx - T);
        if (i >= nx || r < 0 || r >= T) continue;
        const float *c = g->pml + ((size_t)(s * 2 + 1) * 4) * T;
        float ra1 = c[r], rb = c[T + r], re = c[2 * T + r], rf = c[3 * T + r];
        float *hyr = g->hy + IDX(i, 0), *pr = g->phx[s][1] + (size_t)r * ny;
        const float *ezn = g->ez + IDX(i + 1, 0);
        for (int j = j0; j <= jx; j++) {
            float de = (ezn[j] - ezr[j]) * g->inv_dx;
            hyr[j] += db * (ra1 * de + rb * pr[j]);
            pr[j] = re * pr[j] - rf * de;
        }
    }
    /* y slabs: hx on columns 0..T-1 and ny-T..ny-1 of rows < nx */
    if (i >= nx) return;
    for (int s = 0; s < 2; s++) {
        const float *c = g->pml + ((size_t)((2 + s) * 2 + 1) * 4) * T;
        const float *restrict c0 = c, *restrict c1 = c + T, *restrict c2 = c + 2 * T, *restrict c3 = c + 3 * T;
        const int js = s == 0 ? 0 : ny - T;
        float *restrict h = hxr + js, *restrict pr = g->phy[s][1] + (size_t)i * T;
        const float *restrict e = ezr + js;
        const float idy = g->inv_dy;
        const int r0 = MAX(0, j0 - js), r1 = MIN(T - 1, j1 - js);
        for (int r = r0; r <= r1; r++) {
            float de = (e[r + 1] - e[r]) * idy;
            h[r] -= db * (c0[r] * de + c1[r] * pr[r]);
            pr[r] = c2[r] * pr[r] - c3[r] * de;
        }
    }
}

/* E update of row i over columns j0..j1 (1 <= i < nx, with Debye), then its share of the
 * E-PML (0 <= i < nx). */
static void e_row(const Grid *g, int i, int j0, int j1) {
    const int nx = g->nx, ny = g->ny, P = g->P, T = g->T;
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1);
    const size_t o = IDX(i, 0);
    float *restrict ezr = g->ez + o;
    const float *restrict hyr = g->hy + o, *restrict hxr = g->hx + o;
    const float *restrict cbr = g->cb + o;
    const int ja = MAX(j0, 1), jb = MIN(j1, ny - 1); /* interior Ez columns */
    if (i >= 1) {
        const float *restrict hyp = g->hy + IDX(i - 1, 0);
        const float *restrict car = g->ca + o;
        const float idx = g->inv_dx, idy = g->inv_dy;
        if (P == 0) {
            for (int j = ja; j <= jb; j++)
                ezr[j] = car[j] * ezr[j] + (cbr[j] * idx) * (hyr[j] - hyp[j]) - (cbr[j] * idy) * (hxr[j] - hxr[j - 1]);
        } else if (P == 1) {
            /* one pole (every soil of the datasets): the three passes below fused into one, the
             * same operations per node in the same order (0 + ep tb, as the accumulator starts) */
            float *restrict t = g->tz + o;
            const float *restrict z = g->zt + o;
            const float ep = g->e0eqt2[0], eq = g->eqt[0];
            for (int j = ja; j <= jb; j++) {
                const float e = ezr[j], tb = t[j] - z[j] * e;
                const float phi = 0.0f + ep * tb;
                t[j] = eq * tb + z[j] * e;
                ezr[j] = car[j] * e + (cbr[j] * idx) * (hyr[j] - hyp[j]) - (cbr[j] * idy) * (hxr[j] - hxr[j - 1])
                         - cbr[j] * phi;
            }
        } else {
            /* pole-major passes over the row keep every loop vectorisable */
            float *restrict pr = g->phirow;
            for (int j = ja; j <= jb; j++) pr[j] = 0.0f;
            for (int p = 0; p < P; p++) {
                float *restrict t = g->tz + (size_t)p * N + o;
                const float *restrict z = g->zt + (size_t)p * N + o;
                const float ep = g->e0eqt2[p], eq = g->eqt[p];
                for (int j = ja; j <= jb; j++) {
                    float tb = t[j] - z[j] * ezr[j];
                    pr[j] += ep * tb;
                    t[j] = eq * tb + z[j] * ezr[j];
                }
            }
            for (int j = ja; j <= jb; j++)
                ezr[j] = car[j] * ezr[j] + (cbr[j] * idx) * (hyr[j] - hyp[j]) - (cbr[j] * idy) * (hxr[j] - hxr[j - 1])
                         - cbr[j] * pr[j];
        }
    }
    if (T == 0) return;
    /* x slabs: Ez on rows 1..T and nx-T..nx-1 */
    const int jx = MIN(j1, ny - 1);
    for (int s = 0; s < 2; s++) {
        int r = s == 0 ? i - 1 : i - (nx - T);
        if (i < 1 || r < 0 || r >= T) continue;
        const float *c = g->pml + ((size_t)(s * 2) * 4) * T;
        float ra1 = c[r], rb = c[T + r], re = c[2 * T + r], rf = c[3 * T + r];
        float *pr = g->phx[s][0] + (size_t)r * ny;
        const float *hyp = g->hy + IDX(i - 1, 0);
        for (int j = j0; j <= jx; j++) {
            float dh = (hyr[j] - hyp[j]) * g->inv_dx;
            ezr[j] += cbr[j] * (ra1 * dh + rb * pr[j]);
            pr[j] = re * pr[j] - rf * dh;
        }
    }
    /* y slabs: Ez on columns 1..T and ny-T..ny-1 of every row < nx */
    for (int s = 0; s < 2; s++) {
        const float *c = g->pml + ((size_t)((2 + s) * 2) * 4) * T;
        const float *restrict c0 = c, *restrict c1 = c + T, *restrict c2 = c + 2 * T, *restrict c3 = c + 3 * T;
        const int js = s == 0 ? 1 : ny - T;
        float *restrict e = ezr + js, *restrict pr = g->phy[s][0] + (size_t)i * T;
        const float *restrict h = hxr + js, *restrict cbs = cbr + js;
        const float idy = g->inv_dy;
        const int r0 = MAX(0, j0 - js), r1 = MIN(T - 1, j1 - js);
        for (int r = r0; r <= r1; r++) {
            float dh = (h[r] - h[r - 1]) * idy;
            e[r] -= cbs[r] * (c0[r] * dh + c1[r] * pr[r]);
            pr[r] = c2[r] * pr[r] - c3[r] * dh;
        }
    }
}

static int run_trace(int nx, int ny, int n_iter, const float *ca, const float *cb,
                     float dbx, float dby, float db, int P,
                     const float *e0eqt2, const float *eqt, const float *zt, int T,
                     const float *pml, int si, int sj, int ri, int rj, const float *src_values,
                     float inv_dx, float inv_dy, int cone, float *out) {
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1);
    const size_t nphi = 2 * (size_t)T * (size_t)(ny + nx) * 2;
    Grid g = {nx, ny, P, T, ca, cb, zt, e0eqt2, eqt, pml, dbx, dby, db, inv_dx, inv_dy,
              calloc(N, sizeof(float)), calloc(N, sizeof(float)), calloc(N, sizeof(float)),
              P > 0 ? calloc((size_t)P * N, sizeof(float)) : NULL, calloc((size_t)ny + 1, sizeof(float)),
              {{NULL, NULL}, {NULL, NULL}}, {{NULL, NULL}, {NULL, NULL}}};
    float *phi = T > 0 ? calloc(nphi, sizeof(float)) : NULL;
    if (!g.ez || !g.hx || !g.hy || !g.phirow || (P > 0 && !g.tz) || (T > 0 && !phi)) {
        free(g.ez); free(g.hx); free(g.hy); free(g.tz); free(phi); free(g.phirow);
        return 1;
    }
    /* phi blocks: x0 E, x0 H, xmax E, xmax H (T x ny each), y0 E, y0 H, ymax E, ymax H (nx x T) */
    {
        float *p = phi;
        for (int s = 0; s < 2; s++) for (int part = 0; part < 2; part++) { g.phx[s][part] = p; p += (size_t)T * ny; }
        for (int s = 0; s < 2; s++) for (int part = 0; part < 2; part++) { g.phy[s][part] = p; p += (size_t)T * nx; }
    }
    const size_t s_ez = IDX(si, sj), r_at = IDX(ri, rj);

    const int whole = nx + ny + 2; /* a radius that covers the grid from any node */
    for (int n = 0; n < n_iter; n++) {
        out[n] = g.ez[r_at];
        out[n_iter + n] = g.hx[r_at];
        out[2 * n_iter + n] = g.hy[r_at];
        /* radii (Manhattan, in nodes) of the source's reach and of the receiver's remaining horizon */
        const int rs = cone ? MIN(n + CONE_PAD, whole) : whole;
        const int rr = cone ? MIN(n_iter - n + CONE_PAD, whole) : whole;
        const int i0 = MAX(0, MAX(si - rs, ri - rr)), i1 = MIN(nx, MIN(si + rs, ri + rr));
        for (int i = i0; i <= i1; i++) {
            const int ws = rs - abs(i - si), wr = rr - abs(i - ri);
            const int j0 = MAX(0, MAX(sj - ws, rj - wr)), j1 = MIN(ny, MIN(sj + ws, rj + wr));
            if (ws < 0 || wr < 0 || j0 > j1) continue;
            h_row(&g, i, j0, j1);
            if (i < nx) e_row(&g, i, j0, j1);
        }
        g.ez[s_ez] -= src_values[n];
    }
    free(g.ez); free(g.hx); free(g.hy); free(g.tz); free(phi); free(g.phirow);
    return 0;
}

int acgpr_fdtd2d_run(int B, int nx, int ny, int n_iter, const int32_t *model_index,
                     const float *ca, const float *cb,
                     float dbx, float dby, float db, int P, const float *e0eqt2,
                     const float *eqt, const float *zt, int T, const float *pml,
                     const int32_t *src, const int32_t *rx, const float *src_values,
                     float inv_dx, float inv_dy, int cone, int threads, float *out) {
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1);
    int failures = 0;
    const int team = threads > 0 ? threads : omp_get_max_threads();
#pragma omp parallel num_threads(team) reduction(+ : failures)
    {
#ifdef __SSE__
        const unsigned int saved_csr = _mm_getcsr(); /* the caller's float mode comes back after the run */
#endif
        flush_denormals();
#pragma omp for schedule(dynamic, 1)
        for (int b = 0; b < B; b++) {
            const size_t m = (size_t)model_index[b];
            failures += run_trace(nx, ny, n_iter, ca + m * N, cb + m * N,
                                  dbx, dby, db, P, e0eqt2, eqt, P > 0 ? zt + m * (size_t)P * N : NULL,
                                  T, pml + m * 32 * (size_t)T, src[2 * b], src[2 * b + 1],
                                  rx[2 * b], rx[2 * b + 1], src_values + (size_t)b * n_iter,
                                  inv_dx, inv_dy, cone, out + (size_t)b * 3 * n_iter);
        }
#ifdef __SSE__
        _mm_setcsr(saved_csr);
#endif
    }
    return failures;
}
