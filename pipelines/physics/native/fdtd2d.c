/* acgpr native CPU kernel: the 2-D TMz Yee update of pipelines/physics/solver_torch.py,
 * one trace per OpenMP task so that each trace's fields stay in the core's cache for the
 * whole time loop. Same update order and float32 arithmetic as the torch solver.
 *
 * Layouts (C order): node arrays (M, nx+1, ny+1); zt (M, P, nx+1, ny+1);
 * pml (M, 4 sides [x0, xmax, y0, ymax], 2 parts [E, H], 4 coefficients [RA-1, RB, RE, RF], T)
 * with coefficients already in array-index order; src, rx (B, 2); src_values (B, n_iter);
 * out (B, 3, n_iter) for Ez, Hx, Hy at the receiver.
 */
#include <stdlib.h>
#include <string.h>
#include <stdint.h>
#ifdef __SSE__
#include <xmmintrin.h>
#endif

#define IDX(i, j) ((size_t)(i) * (size_t)(ny + 1) + (size_t)(j))

static void flush_denormals(void) {
#ifdef __SSE__
    _mm_setcsr(_mm_getcsr() | 0x8040); /* flush-to-zero and denormals-are-zero */
#endif
}

static int run_trace(int nx, int ny, int n_iter, const float *ca, const float *cbx,
                     const float *cby, const float *cb, float dbx, float dby, float db, int P,
                     const float *e0eqt2, const float *eqt, const float *zt, int T,
                     const float *pml, int si, int sj, int ri, int rj, const float *src_values,
                     float inv_dx, float inv_dy, float *out) {
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1);
    const size_t nphi = 2 * (size_t)T * (size_t)(ny + nx) * 2;
    float *ez = calloc(N, sizeof(float));
    float *hx = calloc(N, sizeof(float));
    float *hy = calloc(N, sizeof(float));
    float *tz = P > 0 ? calloc((size_t)P * N, sizeof(float)) : NULL;
    float *phi = T > 0 ? calloc(nphi, sizeof(float)) : NULL;
    float *phirow = calloc((size_t)ny + 1, sizeof(float));
    if (!ez || !hx || !hy || !phirow || (P > 0 && !tz) || (T > 0 && !phi)) {
        free(ez); free(hx); free(hy); free(tz); free(phi); free(phirow);
        return 1;
    }
    /* phi blocks: x0 E, x0 H, xmax E, xmax H (T x ny each), y0 E, y0 H, ymax E, ymax H (nx x T) */
    float *phx[2][2], *phy[2][2];
    {
        float *p = phi;
        for (int s = 0; s < 2; s++) for (int part = 0; part < 2; part++) { phx[s][part] = p; p += (size_t)T * ny; }
        for (int s = 0; s < 2; s++) for (int part = 0; part < 2; part++) { phy[s][part] = p; p += (size_t)T * nx; }
    }
    const size_t s_ez = IDX(si, sj), r_at = IDX(ri, rj);

    for (int n = 0; n < n_iter; n++) {
        out[n] = ez[r_at];
        out[n_iter + n] = hx[r_at];
        out[2 * n_iter + n] = hy[r_at];

        /* H update */
        for (int i = 0; i <= nx; i++) {
            float *restrict hxr = hx + IDX(i, 0);
            const float *restrict ezr = ez + IDX(i, 0);
            for (int j = 0; j < ny; j++) hxr[j] -= dby * (ezr[j + 1] - ezr[j]);
            if (i < nx) {
                float *restrict hyr = hy + IDX(i, 0);
                const float *restrict ezn = ez + IDX(i + 1, 0);
                for (int j = 0; j <= ny; j++) hyr[j] += dbx * (ezn[j] - ezr[j]);
            }
        }
        /* H PML */
        for (int s = 0; s < 2 && T > 0; s++) {
            const float *c = pml + ((size_t)(s * 2 + 1) * 4) * T;
            float *ph = phx[s][1];
            int i0 = s == 0 ? 0 : nx - T;
            for (int r = 0; r < T; r++) {
                int i = i0 + r;
                float ra1 = c[r], rb = c[T + r], re = c[2 * T + r], rf = c[3 * T + r];
                float *hyr = hy + IDX(i, 0), *pr = ph + (size_t)r * ny;
                const float *ezr = ez + IDX(i, 0), *ezn = ez + IDX(i + 1, 0);
                for (int j = 0; j < ny; j++) {
                    float de = (ezn[j] - ezr[j]) * inv_dx;
                    hyr[j] += db * (ra1 * de + rb * pr[j]);
                    pr[j] = re * pr[j] - rf * de;
                }
            }
        }
        for (int s = 0; s < 2 && T > 0; s++) {
            const float *c = pml + ((size_t)((2 + s) * 2 + 1) * 4) * T;
            float *ph = phy[s][1];
            int j0 = s == 0 ? 0 : ny - T;
            for (int i = 0; i < nx; i++) {
                float *hxr = hx + IDX(i, j0), *pr = ph + (size_t)i * T;
                const float *ezr = ez + IDX(i, j0);
                for (int r = 0; r < T; r++) {
                    float de = (ezr[r + 1] - ezr[r]) * inv_dy;
                    hxr[r] -= db * (c[r] * de + c[T + r] * pr[r]);
                    pr[r] = c[2 * T + r] * pr[r] - c[3 * T + r] * de;
                }
            }
        }
        /* E update (with Debye part A) */
        for (int i = 1; i < nx; i++) {
            const size_t o = IDX(i, 0);
            float *restrict ezr = ez + o;
            const float *restrict hyr = hy + o, *restrict hyp = hy + IDX(i - 1, 0), *restrict hxr = hx + o;
            const float *restrict car = ca + o, *restrict cbxr = cbx + o, *restrict cbyr = cby + o;
            if (P == 0) {
                for (int j = 1; j < ny; j++)
                    ezr[j] = car[j] * ezr[j] + cbxr[j] * (hyr[j] - hyp[j]) - cbyr[j] * (hxr[j] - hxr[j - 1]);
            } else {
                /* pole-major passes over the row keep every loop vectorisable */
                const float *restrict cbr = cb + o;
                for (int j = 1; j < ny; j++) phirow[j] = 0.0f;
                for (int p = 0; p < P; p++) {
                    float *restrict t = tz + (size_t)p * N + o;
                    const float *restrict z = zt + (size_t)p * N + o;
                    float *restrict pr = phirow;
                    const float *restrict e = ezr;
                    const float ep = e0eqt2[p], eq = eqt[p];
                    for (int j = 1; j < ny; j++) {
                        pr[j] += ep * t[j];
                        t[j] = eq * t[j] + z[j] * e[j];
                    }
                }
                for (int j = 1; j < ny; j++)
                    ezr[j] = car[j] * ezr[j] + cbxr[j] * (hyr[j] - hyp[j]) - cbyr[j] * (hxr[j] - hxr[j - 1]) - cbr[j] * phirow[j];
            }
        }
        /* E PML */
        for (int s = 0; s < 2 && T > 0; s++) {
            const float *c = pml + ((size_t)(s * 2) * 4) * T;
            float *ph = phx[s][0];
            int i0 = s == 0 ? 1 : nx - T;
            for (int r = 0; r < T; r++) {
                int i = i0 + r;
                float ra1 = c[r], rb = c[T + r], re = c[2 * T + r], rf = c[3 * T + r];
                float *ezr = ez + IDX(i, 0), *pr = ph + (size_t)r * ny;
                const float *hyr = hy + IDX(i, 0), *hyp = hy + IDX(i - 1, 0), *cbr = cb + IDX(i, 0);
                for (int j = 0; j < ny; j++) {
                    float dh = (hyr[j] - hyp[j]) * inv_dx;
                    ezr[j] += cbr[j] * (ra1 * dh + rb * pr[j]);
                    pr[j] = re * pr[j] - rf * dh;
                }
            }
        }
        for (int s = 0; s < 2 && T > 0; s++) {
            const float *c = pml + ((size_t)((2 + s) * 2) * 4) * T;
            float *ph = phy[s][0];
            int j0 = s == 0 ? 1 : ny - T;
            for (int i = 0; i < nx; i++) {
                float *ezr = ez + IDX(i, j0), *pr = ph + (size_t)i * T;
                const float *hxr = hx + IDX(i, j0), *cbr = cb + IDX(i, j0);
                for (int r = 0; r < T; r++) {
                    float dh = (hxr[r] - hxr[r - 1]) * inv_dy;
                    ezr[r] -= cbr[r] * (c[r] * dh + c[T + r] * pr[r]);
                    pr[r] = c[2 * T + r] * pr[r] - c[3 * T + r] * dh;
                }
            }
        }
        /* source, then Debye part B */
        ez[s_ez] -= src_values[n];
        for (int p = 0; p < P; p++) {
            float *restrict t = tz + (size_t)p * N;
            const float *restrict z = zt + (size_t)p * N;
            const float *restrict e = ez;
            for (int i = 1; i < nx; i++) {
                const size_t o = IDX(i, 0);
                for (int j = 1; j < ny; j++) t[o + j] -= z[o + j] * e[o + j];
            }
        }
    }
    free(ez); free(hx); free(hy); free(tz); free(phi); free(phirow);
    return 0;
}

int acgpr_fdtd2d_run(int B, int nx, int ny, int n_iter, const int32_t *model_index,
                     const float *ca, const float *cbx, const float *cby, const float *cb,
                     float dbx, float dby, float db, int P, const float *e0eqt2,
                     const float *eqt, const float *zt, int T, const float *pml,
                     const int32_t *src, const int32_t *rx, const float *src_values,
                     float inv_dx, float inv_dy, float *out) {
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1);
    int failures = 0;
#pragma omp parallel reduction(+ : failures)
    {
        flush_denormals();
#pragma omp for schedule(dynamic, 1)
        for (int b = 0; b < B; b++) {
            const size_t m = (size_t)model_index[b];
            failures += run_trace(nx, ny, n_iter, ca + m * N, cbx + m * N, cby + m * N, cb + m * N,
                                  dbx, dby, db, P, e0eqt2, eqt, P > 0 ? zt + m * (size_t)P * N : NULL,
                                  T, pml + m * 32 * (size_t)T, src[2 * b], src[2 * b + 1],
                                  rx[2 * b], rx[2 * b + 1], src_values + (size_t)b * n_iter,
                                  inv_dx, inv_dy, out + (size_t)b * 3 * n_iter);
        }
    }
    return failures;
}
