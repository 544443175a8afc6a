/* acgpr native CPU kernel, trace lanes: the update of fdtd2d.c with LANES traces of one model
 * advanced together, one trace per SIMD lane (docs/roofline.md, docs/design.md section 3).
 *
 * A B-scan's traces share every coefficient array (ca, cb, zt, the PML's) and differ only in
 * their fields and in where the source and receiver sit. Here the fields of LANES traces are
 * interleaved node by node ([node][lane]), so one load of a node's coefficient serves every
 * lane and each node update is one vector operation across traces. Each lane does exactly the
 * float32 operations of fdtd2d.c, in the same order (no contraction into FMA: -std=c99), so
 * every receiver sample is the same bits as fdtd2d.c's for that trace.
 *
 * Light cone: a row is updated over the hull of the columns every lane's cone needs
 * (fdtd2d.c's rule per lane). A node of one lane updated outside that lane's cone is either
 * still zero with zero neighbours (it stays zero) or out of its receiver's remaining horizon
 * (it can no longer reach the receiver), so the samples stay those of the whole-grid update.
 *
 * Rows: each row's columns are cut into spans of one PML structure, and each span is one pass
 * that does H and then E node by node (the per-node order of fdtd2d.c's h_row then e_row:
 * hx, its y-PML term; hy, its x-PML term; ez with its Debye part, its x-PML term, its y-PML
 * term), so a node's fields are loaded once per step. cbx = cb * inv_dx and cby = cb * inv_dy
 * come in as arrays, the float32 products fdtd2d.c forms node by node. What a row's spans need
 * that does not change from step to step (its PML descriptors, its last column with a Debye
 * pole) is made once per group (RowPlan; docs/roofline.md section 5a).
 *
 * Time blocking (``depth`` > 1): ``depth`` time steps share one sweep over the rows, step
 * n + s working ROW_LAG * s rows behind step n, and at each position the earlier step goes
 * first. Step n + 1's H of row i reads Ez of rows i and i + 1 after step n (step n is a row
 * ahead); its E of row i reads H of rows i - 1 and i of step n + 1 (just done). What it
 * overwrites in row i, step n no longer reads: step n's E of row i + 1 reads Hy of row i of
 * step n, and it ran first at that position. So every read sees the value the one-step sweep
 * sees. The source is added right after its row's update of that step, before any later
 * step reads it; the receiver is recorded right before its row's update. The rows in flight
 * (depth x ROW_LAG) stay in cache while the whole group's fields need not.
 *
 * Layouts as fdtd2d.c, with the lane index innermost for fields: ez, hx, hy (nx+1, ny+1, LANES);
 * tz (P, nx+1, ny+1, LANES); PML phi blocks (T, ny, LANES) and (nx, T, LANES). group_start
 * (G + 1): the traces of group g are group_start[g] .. group_start[g+1]-1 (at most LANES, one
 * model); a group's unused lanes run with a zero source and their samples are dropped.
 * The PML slabs must not meet (2 T < min(nx, ny), as compile_model requires); a run that
 * breaks this, or a group of more than LANES traces, is refused (counted as failed).
 */
#define _POSIX_C_SOURCE 200809L /* sched_yield under -std=c99 */
#include <sched.h>
#include <stdlib.h>
#include <string.h>
#include <stdint.h>
#include <omp.h>
#ifdef __SSE__
#include <xmmintrin.h>
#endif

#ifndef LANES
#define LANES 8
#endif
#define ROW_LAG 1
#define CONE_PAD 3
#define MAX(a, b) ((a) > (b) ? (a) : (b))
#define MIN(a, b) ((a) < (b) ? (a) : (b))

typedef float vf __attribute__((vector_size(4 * LANES)));

#define NODE(i, j) ((size_t)(i) * (size_t)(ny + 1) + (size_t)(j))

typedef struct {
    int nx, ny, P, T;
    const float *ca, *cb, *zt, *e0eqt2, *eqt, *pml;
    const float *cbx, *cby; /* cb * inv_dx and cb * inv_dy, float32 products as fdtd2d.c forms them */
    float dbx, dby, db, inv_dx, inv_dy;
    vf *ez, *hx, *hy, *tz;
    vf *phx[2][2], *phy[2][2]; /* [side][0 = E, 1 = H] */
    const struct RowPlan *rows; /* rows 1 .. nx - 1: their PML terms and poles (row_pml), made once per group */
    const float *ycoef; /* the y slabs' coefficients interleaved, [side][0 = E, 1 = H][T][RA-1, RB, RE, RF] */
} Lanes;

/* One trace lane's probes and source: node indices and its source's values (NULL: unused). */
typedef struct {
    int si[LANES], sj[LANES], ri[LANES], rj[LANES];
    const float *src[LANES];
    float *out[LANES];
    int si_lo, si_hi, ri_lo, ri_hi; /* rows holding a source / a receiver */
} Probes;

static void h_row(const Lanes *g, int i, int j0, int j1) {
    const int nx = g->nx, ny = g->ny, T = g->T;
    vf *restrict hxr = g->hx + NODE(i, 0);
    const vf *restrict ezr = g->ez + NODE(i, 0);
    const float dby = g->dby, dbx = g->dbx, db = g->db;
    const int jx = MIN(j1, ny - 1);
    for (int j = j0; j <= jx; j++) hxr[j] -= dby * (ezr[j + 1] - ezr[j]);
    if (i < nx) {
        vf *restrict hyr = g->hy + NODE(i, 0);
        const vf *restrict ezn = g->ez + NODE(i + 1, 0);
        for (int j = j0; j <= j1; j++) hyr[j] += dbx * (ezn[j] - ezr[j]);
    }
    if (T == 0) return;
    for (int s = 0; s < 2; s++) {
        int r = s == 0 ? i : i - (nx - T);
        if (i >= nx || r < 0 || r >= T) continue;
        const float *c = g->pml + ((size_t)(s * 2 + 1) * 4) * T;
        const float ra1 = c[r], rb = c[T + r], re = c[2 * T + r], rf = c[3 * T + r];
        vf *restrict hyr = g->hy + NODE(i, 0), *restrict pr = g->phx[s][1] + (size_t)r * ny;
        const vf *restrict ezn = g->ez + NODE(i + 1, 0);
        const float idx = g->inv_dx;
        for (int j = j0; j <= jx; j++) {
            const vf de = (ezn[j] - ezr[j]) * idx;
            hyr[j] += db * (ra1 * de + rb * pr[j]);
            pr[j] = re * pr[j] - rf * de;
        }
    }
    if (i >= nx) return;
    for (int s = 0; s < 2; s++) {
        const float *c = g->pml + ((size_t)((2 + s) * 2 + 1) * 4) * T;
        const float *c0 = c, *c1 = c + T, *c2 = c + 2 * T, *c3 = c + 3 * T;
        const int js = s == 0 ? 0 : ny - T;
        vf *restrict h = hxr + js, *restrict pr = g->phy[s][1] + (size_t)i * T;
        const vf *restrict e = ezr + js;
        const float idy = g->inv_dy;
        const int r0 = MAX(0, j0 - js), r1 = MIN(T - 1, j1 - js);
        for (int r = r0; r <= r1; r++) {
            const vf de = (e[r + 1] - e[r]) * idy;
            h[r] -= db * (c0[r] * de + c1[r] * pr[r]);
            pr[r] = c2[r] * pr[r] - c3[r] * de;
        }
    }
}

static void e_interior(const Lanes *g, int i, int ja, int jb) {
    const int nx = g->nx, ny = g->ny, P = g->P;
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1), o = NODE(i, 0);
    vf *restrict ezr = g->ez + o;
    const vf *restrict hyr = g->hy + o, *restrict hxr = g->hx + o, *restrict hyp = g->hy + NODE(i - 1, 0);
    const float *restrict cbr = g->cb + o, *restrict car = g->ca + o;
    const float idx = g->inv_dx, idy = g->inv_dy;
    if (P == 0) {
        for (int j = ja; j <= jb; j++)
            ezr[j] = car[j] * ezr[j] + (cbr[j] * idx) * (hyr[j] - hyp[j]) - (cbr[j] * idy) * (hxr[j] - hxr[j - 1]);
        return;
    }
    if (P == 1) {
        vf *restrict t = g->tz + o;
        const float *restrict z = g->zt + o;
        const float ep = g->e0eqt2[0], eq = g->eqt[0];
        for (int j = ja; j <= jb; j++) {
            const vf e = ezr[j], tb = t[j] - z[j] * e;
            const vf phi = 0.0f + ep * tb;
            t[j] = eq * tb + z[j] * e;
            ezr[j] = car[j] * e + (cbr[j] * idx) * (hyr[j] - hyp[j]) - (cbr[j] * idy) * (hxr[j] - hxr[j - 1])
                     - cbr[j] * phi;
        }
        return;
    }
    /* several poles: node by node, poles in order (fdtd2d.c's pole-major passes do the same
     * operations per node in the same order) */
    for (int j = ja; j <= jb; j++) {
        const vf e = ezr[j];
        vf phi = {0}; /* +0 in every lane, as fdtd2d.c's accumulator starts */
        for (int p = 0; p < P; p++) {
            vf *t = g->tz + (size_t)p * N + o;
            const float z = g->zt[(size_t)p * N + o + j];
            const vf tb = t[j] - z * e;
            phi += g->e0eqt2[p] * tb;
            t[j] = g->eqt[p] * tb + z * e;
        }
        ezr[j] = car[j] * e + (cbr[j] * idx) * (hyr[j] - hyp[j]) - (cbr[j] * idy) * (hxr[j] - hxr[j - 1])
                 - cbr[j] * phi;
    }
}

static void e_row(const Lanes *g, int i, int j0, int j1) {
    const int nx = g->nx, ny = g->ny, T = g->T;
    const size_t o = NODE(i, 0);
    vf *ezr = g->ez + o; /* not restrict: e_interior writes these nodes first */
    const vf *hyr = g->hy + o, *hxr = g->hx + o;
    const float *cbr = g->cb + o;
    if (i >= 1) e_interior(g, i, MAX(j0, 1), MIN(j1, ny - 1));
    if (T == 0) return;
    const int jx = MIN(j1, ny - 1);
    for (int s = 0; s < 2; s++) {
        int r = s == 0 ? i - 1 : i - (nx - T);
        if (i < 1 || r < 0 || r >= T) continue;
        const float *c = g->pml + ((size_t)(s * 2) * 4) * T;
        const float ra1 = c[r], rb = c[T + r], re = c[2 * T + r], rf = c[3 * T + r];
        vf *restrict pr = g->phx[s][0] + (size_t)r * ny;
        const vf *restrict hyp = g->hy + NODE(i - 1, 0);
        const float idx = g->inv_dx;
        for (int j = j0; j <= jx; j++) {
            const vf dh = (hyr[j] - hyp[j]) * idx;
            ezr[j] += cbr[j] * (ra1 * dh + rb * pr[j]);
            pr[j] = re * pr[j] - rf * dh;
        }
    }
    for (int s = 0; s < 2; s++) {
        const float *c = g->pml + ((size_t)((2 + s) * 2) * 4) * T;
        const float *c0 = c, *c1 = c + T, *c2 = c + 2 * T, *c3 = c + 3 * T;
        const int js = s == 0 ? 1 : ny - T;
        vf *restrict e = ezr + js, *restrict pr = g->phy[s][0] + (size_t)i * T;
        const vf *restrict h = hxr + js;
        const float *restrict cbs = cbr + js;
        const float idy = g->inv_dy;
        const int r0 = MAX(0, j0 - js), r1 = MIN(T - 1, j1 - js);
        for (int r = r0; r <= r1; r++) {
            const vf dh = (h[r] - h[r - 1]) * idy;
            e[r] -= cbs[r] * (c0[r] * dh + c1[r] * pr[r]);
            pr[r] = c2[r] * pr[r] - c3[r] * dh;
        }
    }
}

/* The PML terms a span of one row carries: the x slabs' (one coefficient set per row: hy's
 * H part, ez's E part) and the y slabs' (coefficients per column, offset so that column j
 * reads index j: hx's H part, ez's E part); NULL where the span has none. */
typedef struct {
    float hy_x[4], ez_x[4];   /* [RA-1, RB, RE, RF] of the row's x slab */
    vf *hy_xphi, *ez_xphi;    /* phi of the row, indexed by column */
    const float *hx_y, *ez_y; /* [T][4] (Lanes.ycoef), indexed by column - hx_js / ez_js */
    vf *hx_yphi, *ez_yphi;    /* phi of the row, indexed as the coefficients */
    int hx_js, ez_js;
} SpanPml;

/* Row i's plan, made once per group: the x slab's flags (HYX, EZX) and both sides' SpanPml
 * (row_pml), and with one Debye pole the last column whose node has one (zt != 0; -1: none).
 * Beyond it the pole's update is skipped: with zt = 0 the node's pole state stays +0, its
 * phi is +0 and ez - cb * (+0) is ez, so the samples keep their bits. */
typedef struct RowPlan {
    int xflags, pole_hi;
    SpanPml side[2];
} RowPlan;

enum { HXY = 1, EZY = 2, HYX = 4, EZX = 8, DEB = 16 };

/* H then E of every node of row i over columns ja..jb (1 <= i < nx, 1 <= ja, jb < ny, at most
 * one Debye pole), with the PML terms ``flags`` names: per node the operations of fdtd2d.c's
 * passes in their order (hx, its y-PML; hy, its x-PML; ez, its Debye part, its x-PML, its y-PML). */
static inline __attribute__((always_inline)) void span(const Lanes *g, int i, int ja, int jb,
                                                       const int flags, const SpanPml *q) {
    const int ny = g->ny;
    const size_t o = NODE(i, 0);
    vf *restrict ezr = g->ez + o, *restrict hxr = g->hx + o, *restrict hyr = g->hy + o;
    const vf *restrict ezn = g->ez + NODE(i + 1, 0), *restrict hyp = g->hy + NODE(i - 1, 0);
    const float *restrict cbr = g->cb + o, *restrict car = g->ca + o;
    const float *restrict cbx = g->cbx + o, *restrict cby = g->cby + o;
    const float dby = g->dby, dbx = g->dbx, db = g->db, idx = g->inv_dx, idy = g->inv_dy;
    vf *restrict tz = (flags & DEB) ? g->tz + o : NULL;
    const float *restrict z = (flags & DEB) ? g->zt + o : NULL;
    const float ep = (flags & DEB) ? g->e0eqt2[0] : 0.0f, eq = (flags & DEB) ? g->eqt[0] : 0.0f;
    /* the PML terms' pointers and coefficients as locals: stores through the vf pointers could
     * alias *q's float fields, so that read inside the loop they would be reloaded at every node */
    const float hyx0 = q->hy_x[0], hyx1 = q->hy_x[1], hyx2 = q->hy_x[2], hyx3 = q->hy_x[3];
    const float ezx0 = q->ez_x[0], ezx1 = q->ez_x[1], ezx2 = q->ez_x[2], ezx3 = q->ez_x[3];
    vf *restrict hy_xphi = (flags & HYX) ? q->hy_xphi : NULL, *restrict ez_xphi = (flags & EZX) ? q->ez_xphi : NULL;
    const int hx_js = (flags & HXY) ? q->hx_js : 0, ez_js = (flags & EZY) ? q->ez_js : 0;
    vf *restrict hx_yphi = (flags & HXY) ? q->hx_yphi : NULL, *restrict ez_yphi = (flags & EZY) ? q->ez_yphi : NULL;
    /* one pointer for a y slab's four coefficients of a column: fewer live pointers than the loop
     * has registers for (four arrays each spilled them to the stack) */
    const float *restrict hyc = (flags & HXY) ? q->hx_y : NULL, *restrict eyc = (flags & EZY) ? q->ez_y : NULL;
    vf e_next = ezr[ja], hx_prev = hxr[ja - 1];
    for (int j = ja; j <= jb; j++) {
        const vf e = e_next;
        e_next = ezr[j + 1];
        vf hx = hxr[j] - dby * (e_next - e);
        if (flags & HXY) {
            const int r = j - hx_js;
            const vf de = (e_next - e) * idy, p = hx_yphi[r];
            const float *c = hyc + 4 * (size_t)r;
            hx -= db * (c[0] * de + c[1] * p);
            hx_yphi[r] = c[2] * p - c[3] * de;
        }
        vf hy = hyr[j] + dbx * (ezn[j] - e);
        if (flags & HYX) {
            const vf de = (ezn[j] - e) * idx, p = hy_xphi[j];
            hy += db * (hyx0 * de + hyx1 * p);
            hy_xphi[j] = hyx2 * p - hyx3 * de;
        }
        hxr[j] = hx;
        hyr[j] = hy;
        vf en;
        if (flags & DEB) {
            const vf tb = tz[j] - z[j] * e;
            const vf phi = 0.0f + ep * tb;
            tz[j] = eq * tb + z[j] * e;
            en = car[j] * e + cbx[j] * (hy - hyp[j]) - cby[j] * (hx - hx_prev) - cbr[j] * phi;
        } else {
            en = car[j] * e + cbx[j] * (hy - hyp[j]) - cby[j] * (hx - hx_prev);
        }
        if (flags & EZX) {
            const vf dh = (hy - hyp[j]) * idx, p = ez_xphi[j];
            en += cbr[j] * (ezx0 * dh + ezx1 * p);
            ez_xphi[j] = ezx2 * p - ezx3 * dh;
        }
        if (flags & EZY) {
            const int r = j - ez_js;
            const vf dh = (hx - hx_prev) * idy, p = ez_yphi[r];
            const float *c = eyc + 4 * (size_t)r;
            en -= cbr[j] * (c[0] * dh + c[1] * p);
            ez_yphi[r] = c[2] * p - c[3] * dh;
        }
        ezr[j] = en;
        hx_prev = hx;
    }
}

/* span() with the row's flags as constants, so that each case compiles to its own loop; yflags
 * carries HXY, EZY and DEB. */
static void span_row(const Lanes *g, int i, int ja, int jb, int yflags, int xflags, const SpanPml *q) {
    if (ja > jb) return;
#define SPAN_X(Y)                                                                 \
    switch (xflags) {                                                             \
    case 0: span(g, i, ja, jb, (Y), q); break;                                    \
    case HYX: span(g, i, ja, jb, (Y) | HYX, q); break;                            \
    case EZX: span(g, i, ja, jb, (Y) | EZX, q); break;                            \
    default: span(g, i, ja, jb, (Y) | HYX | EZX, q); break;                       \
    }
    switch (yflags) {
    case 0: SPAN_X(0); break;
    case EZY: SPAN_X(EZY); break;
    case HXY | EZY: SPAN_X(HXY | EZY); break;
    case DEB: SPAN_X(DEB); break;
    case DEB | EZY: SPAN_X(DEB | EZY); break;
    default: SPAN_X(DEB | HXY | EZY); break;
    }
#undef SPAN_X
}

/* Row i's PML terms: the x slab's (returns the HYX / EZX flags) into both sides' SpanPml, and
 * the y slabs' pointers of the left (s = 0) and right (s = 1) side. */
static int row_pml(const Lanes *g, int i, SpanPml side[2]) {
    const int nx = g->nx, ny = g->ny, T = g->T;
    int xflags = 0;
    memset(side, 0, 2 * sizeof *side);
    for (int s = 0; s < 2; s++) {
        const int rh = s == 0 ? i : i - (nx - T), re = s == 0 ? i - 1 : i - (nx - T);
        const float *ch = g->pml + ((size_t)(s * 2 + 1) * 4) * T, *ce = g->pml + ((size_t)(s * 2) * 4) * T;
        for (int k = 0; k < 2; k++) {
            if (rh >= 0 && rh < T) {
                for (int c = 0; c < 4; c++) side[k].hy_x[c] = ch[(size_t)c * T + rh];
                side[k].hy_xphi = g->phx[s][1] + (size_t)rh * ny;
            }
            if (re >= 0 && re < T) {
                for (int c = 0; c < 4; c++) side[k].ez_x[c] = ce[(size_t)c * T + re];
                side[k].ez_xphi = g->phx[s][0] + (size_t)re * ny;
            }
        }
        if (rh >= 0 && rh < T) xflags |= HYX;
        if (re >= 0 && re < T) xflags |= EZX;
    }
    for (int s = 0; s < 2; s++) {
        side[s].hx_y = g->ycoef + (size_t)(s * 2 + 1) * T * 4;
        side[s].ez_y = g->ycoef + (size_t)(s * 2) * T * 4;
        side[s].hx_js = s == 0 ? 0 : ny - T;
        side[s].ez_js = s == 0 ? 1 : ny - T;
        side[s].hx_yphi = g->phy[s][1] + (size_t)i * T;
        side[s].ez_yphi = g->phy[s][0] + (size_t)i * T;
    }
    return xflags;
}

/* Columns ja..jb of row i in spans of one structure: with one Debye pole, the columns up to
 * pole_hi with the pole's update and those beyond without (RowPlan). */
static void pole_split(const Lanes *g, int i, int ja, int jb, int yflags, int xflags, const SpanPml *q, int pole_hi) {
    if (g->P == 0) {
        span_row(g, i, ja, jb, yflags, xflags, q);
        return;
    }
    span_row(g, i, ja, MIN(jb, pole_hi), yflags | DEB, xflags, q);
    span_row(g, i, MAX(ja, pole_hi + 1), jb, yflags, xflags, q);
}

/* Column 0 of row i (1 <= i < nx), as fdtd2d.c's h_row and e_row do it there: hx with its
 * y-PML term (left slab, its first column), hy with its x-PML term, and ez only its x-PML term
 * (the boundary's ez has no curl update). */
static inline void edge_first(const Lanes *g, int i, int xflags, const SpanPml *q) {
    const int ny = g->ny, T = g->T; /* q: the row's left side (RowPlan.side[0]) */
    const size_t o = NODE(i, 0);
    vf *restrict ezr = g->ez + o, *restrict hxr = g->hx + o, *restrict hyr = g->hy + o;
    const vf e = ezr[0], e1 = ezr[1], en = g->ez[NODE(i + 1, 0)];
    const float db = g->db;
    vf hx = hxr[0] - g->dby * (e1 - e);
    vf hy = hyr[0] + g->dbx * (en - e);
    if (xflags & HYX) {
        const vf de = (en - e) * g->inv_dx, p = q->hy_xphi[0];
        hy += db * (q->hy_x[0] * de + q->hy_x[1] * p);
        q->hy_xphi[0] = q->hy_x[2] * p - q->hy_x[3] * de;
    }
    if (T > 0) { /* the left slab's first column: hx_js = 0 */
        const float *c = q->hx_y;
        const vf de = (e1 - e) * g->inv_dy, p = q->hx_yphi[0];
        hx -= db * (c[0] * de + c[1] * p);
        q->hx_yphi[0] = c[2] * p - c[3] * de;
    }
    hxr[0] = hx;
    hyr[0] = hy;
    if (xflags & EZX) {
        const vf dh = (hy - g->hy[NODE(i - 1, 0)]) * g->inv_dx, p = q->ez_xphi[0];
        ezr[0] += g->cb[o] * (q->ez_x[0] * dh + q->ez_x[1] * p);
        q->ez_xphi[0] = q->ez_x[2] * p - q->ez_x[3] * dh;
    }
}

/* Row i over columns j0..j1 as fdtd2d.c's h_row then e_row, node by node in spans of one
 * PML structure: [0] by edge_first, [1, T-1] with both y-slab terms, [T] with ez's only,
 * [T+1, ny-T-1] with none, [ny-T, ny-1] with both, [ny] only hy's curl (its other terms fall
 * outside fdtd2d.c's loops); row 0, row nx and multi-pole media take the generic passes. */
static void row_update(const Lanes *g, int i, int j0, int j1) {
    const int nx = g->nx, ny = g->ny, T = g->T;
    if (i == 0 || i == nx || g->P > 1) {
        h_row(g, i, j0, j1);
        if (i < nx) e_row(g, i, j0, j1);
        return;
    }
    const RowPlan *rp = g->rows + i;
    const int xflags = rp->xflags;
    if (j0 == 0) edge_first(g, i, xflags, &rp->side[0]);
    if (T > 0) {
        pole_split(g, i, MAX(j0, 1), MIN(j1, T - 1), HXY | EZY, xflags, &rp->side[0], rp->pole_hi);
        pole_split(g, i, MAX(j0, T), MIN(j1, T), EZY, xflags, &rp->side[0], rp->pole_hi);
    }
    pole_split(g, i, MAX(j0, T > 0 ? T + 1 : 1), MIN(j1, ny - T - 1), 0, xflags, &rp->side[0], rp->pole_hi);
    if (T > 0) pole_split(g, i, MAX(j0, ny - T), MIN(j1, ny - 1), HXY | EZY, xflags, &rp->side[1], rp->pole_hi);
    if (j1 == ny) {
        vf *hyr = g->hy + NODE(i, ny);
        *hyr += g->dbx * (g->ez[NODE(i + 1, ny)] - g->ez[NODE(i, ny)]);
    }
}

/* Rows and, per row, the hull of columns that step n must update (every lane's cone). */
typedef struct {
    int rs, rr, i0, i1, whole;
} Cone;

static Cone cone_of(const Lanes *g, const Probes *p, int n, int n_iter, int cone) {
    const int whole = g->nx + g->ny + 2;
    Cone c = {cone ? MIN(n + CONE_PAD, whole) : whole, cone ? MIN(n_iter - n + CONE_PAD, whole) : whole,
              g->nx + 1, -1, !cone};
    for (int l = 0; l < LANES; l++) {
        c.i0 = MIN(c.i0, MAX(0, MAX(p->si[l] - c.rs, p->ri[l] - c.rr)));
        c.i1 = MAX(c.i1, MIN(g->nx, MIN(p->si[l] + c.rs, p->ri[l] + c.rr)));
    }
    return c;
}

static int row_columns(const Lanes *g, const Probes *p, const Cone *c, int i, int *j0, int *j1) {
    if (c->whole) {
        *j0 = 0;
        *j1 = g->ny;
        return 1;
    }
    /* branch-free over the lanes (an idle lane repeats lane 0's probes), so it vectorises */
    int lo = g->ny + 1, hi = -1;
    for (int l = 0; l < LANES; l++) {
        const int ws = c->rs - abs(i - p->si[l]), wr = c->rr - abs(i - p->ri[l]);
        const int a = MAX(0, MAX(p->sj[l] - ws, p->rj[l] - wr)), b = MIN(g->ny, MIN(p->sj[l] + ws, p->rj[l] + wr));
        const int ok = (ws >= 0) & (wr >= 0) & (a <= b);
        lo = MIN(lo, ok ? a : g->ny + 1);
        hi = MAX(hi, ok ? b : -1);
    }
    *j0 = lo;
    *j1 = hi;
    return lo <= hi;
}

static void record(const Lanes *g, const Probes *p, int n, int n_iter, int i) {
    const int ny = g->ny;
    if (i < p->ri_lo || i > p->ri_hi) return;
    for (int l = 0; l < LANES; l++) {
        if (!p->out[l] || p->ri[l] != i) continue;
        const size_t at = NODE(p->ri[l], p->rj[l]);
        p->out[l][n] = g->ez[at][l];
        p->out[l][n_iter + n] = g->hx[at][l];
        p->out[l][2 * n_iter + n] = g->hy[at][l];
    }
}

static void inject(const Lanes *g, const Probes *p, int n, int i) {
    const int ny = g->ny;
    if (i < p->si_lo || i > p->si_hi) return;
    for (int l = 0; l < LANES; l++)
        if (p->src[l] && p->si[l] == i) g->ez[NODE(p->si[l], p->sj[l])][l] -= p->src[l][n];
}

/* Step n's work on row i: record, H, E, source (the one-step sweep's order for that row). */
static void step_row(const Lanes *g, const Probes *p, const Cone *c, int n, int n_iter, int i) {
    record(g, p, n, n_iter, i);
    int j0, j1;
    if (i >= c->i0 && i <= c->i1 && row_columns(g, p, c, i, &j0, &j1)) {
        row_update(g, i, j0, j1);
    }
    inject(g, p, n, i);
}

/* Steps n0 .. n0 + k - 1 in one sweep of the rows, step n0 + s lagging ROW_LAG * s rows. */
static void sweep(const Lanes *g, const Probes *p, int n0, int k, int n_iter, int cone) {
    Cone c[64];
    for (int s = 0; s < k; s++) c[s] = cone_of(g, p, n0 + s, n_iter, cone);
    const int nx = g->nx, last = nx + ROW_LAG * (k - 1);
    for (int w = 0; w <= last; w++)
        for (int s = 0; s < k; s++) {
            const int i = w - ROW_LAG * s;
            if (i >= 0 && i <= nx) step_row(g, p, &c[s], n0 + s, n_iter, i);
        }
}

/* n zeroed vectors, 64-byte aligned, from calloc (*raw: the block to free): a large block
 * comes as untouched zero pages, so nodes the light cone never reaches take no memory. */
static vf *zeroed(size_t n, void **raw) {
    *raw = calloc(n + (64 + sizeof(vf) - 1) / sizeof(vf), sizeof(vf)); /* room to align to 64 */
    if (!*raw) return NULL;
    return (vf *)(((uintptr_t)*raw + 63) & ~(uintptr_t)63);
}

/* A group's fields, PML memory and row plans (the blocks to free in raw). */
typedef struct {
    void *raw[3];
    RowPlan *rows;
    float *ycoef;
} Buffers;

static void free_group(Buffers *b) {
    free(b->rows); free(b->ycoef);
    free(b->raw[0]); free(b->raw[1]); free(b->raw[2]);
    memset(b, 0, sizeof *b);
}

/* Allocates g's fields (zero) and makes its row plans; returns 1 (nothing held) when memory
 * runs out. */
static int alloc_group(Lanes *g, Buffers *b) {
    const int nx = g->nx, ny = g->ny, T = g->T, P = g->P;
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1);
    memset(b, 0, sizeof *b);
    vf *fields = zeroed(3 * N, &b->raw[0]), *tz = P > 0 ? zeroed((size_t)P * N, &b->raw[1]) : NULL;
    vf *phi = T > 0 ? zeroed(2 * (size_t)T * (size_t)(ny + nx) * 2, &b->raw[2]) : NULL;
    b->rows = calloc((size_t)(nx + 1), sizeof *b->rows); /* no PML: every row's flags zero */
    b->ycoef = malloc(sizeof(float) * 16 * (size_t)MAX(T, 1));
    if (!fields || (P > 0 && !tz) || (T > 0 && !phi) || !b->rows || !b->ycoef) {
        free_group(b);
        return 1;
    }
    g->ez = fields; g->hx = fields + N; g->hy = fields + 2 * N; g->tz = tz;
    if (T > 0) {
        vf *q = phi;
        for (int s = 0; s < 2; s++) for (int part = 0; part < 2; part++) { g->phx[s][part] = q; q += (size_t)T * ny; }
        for (int s = 0; s < 2; s++) for (int part = 0; part < 2; part++) { g->phy[s][part] = q; q += (size_t)T * nx; }
    }
    for (int s = 0; s < 2; s++)
        for (int part = 0; part < 2; part++)
            for (int r = 0; r < T; r++)
                for (int c = 0; c < 4; c++)
                    b->ycoef[((size_t)(s * 2 + part) * T + r) * 4 + c] = g->pml[((size_t)((2 + s) * 2 + part) * 4 + c) * T + r];
    g->ycoef = b->ycoef;
    for (int i = 1; i < nx; i++) {
        if (T > 0) b->rows[i].xflags = row_pml(g, i, b->rows[i].side);
        b->rows[i].pole_hi = -1;
        if (P == 1)
            for (int j = ny; j >= 0; j--)
                if (g->zt[NODE(i, j)] != 0.0f) { b->rows[i].pole_hi = j; break; }
    }
    g->rows = b->rows;
    return 0;
}

static int run_group(Lanes g, const Probes *p, int n_iter, int cone, int depth) {
    Buffers b;
    if (alloc_group(&g, &b)) return 1;
    const int k = MAX(1, MIN(depth, 64));
    for (int n0 = 0; n0 < n_iter; n0 += k) sweep(&g, p, n0, MIN(k, n_iter - n0), n_iter, cone);
    free_group(&b);
    return 0;
}

/* --- one group, several threads (docs/roofline.md section 5c) ------------------------------
 * When a run has fewer groups than threads, the threads of a group share its sweeps: of the
 * k steps of a sweep, member r of m does steps r k / m .. (r + 1) k / m - 1 at every position
 * w, in the one-thread sweep's order. Member r does position w only once member r - 1 has done
 * it: what r - 1 does at later positions touches rows above those r reads at w, and each row's
 * last write by r - 1 is the step r reads, so every read sees the value of the one-thread sweep.
 * Member 0 does position w of a sweep once the last member has done position w + k of the
 * sweep before (or all of it): the last step reads row w there, at the latest for row w + 1's E.
 * Each member posts its positions on its own cache line; the samples are the same bits. */
typedef struct {
    long done; /* sweep q's position w done: q * stride + w + 1; monotone */
    char pad[64 - sizeof(long)];
} Post;

/* Spins until the post reaches value; yields the core now and then, so that a crew with more
 * threads than free cores still moves on. */
static void wait_post(const Post *post, long value) {
    for (unsigned spins = 1; __atomic_load_n(&post->done, __ATOMIC_ACQUIRE) < value; spins++) {
        if (spins % 2048 == 0) sched_yield();
#if defined(__x86_64__) || defined(__i386__)
        else __builtin_ia32_pause();
#endif
    }
}

static void sweep_member(const Lanes *g, const Probes *p, int n_iter, int cone, int depth, Post *posts,
                         int r, int m) {
    const int nx = g->nx, k = MAX(1, MIN(depth, 64));
    const int last_full = nx + ROW_LAG * (k - 1);
    const long stride = (long)last_full + 2; /* beyond any sweep's last position + 1 */
    Cone c[64];
    long q = 0;
    for (int n0 = 0; n0 < n_iter; n0 += k, q++) {
        const int kk = MIN(k, n_iter - n0), s0 = r * kk / m, s1 = (r + 1) * kk / m;
        for (int s = s0; s < s1; s++) c[s] = cone_of(g, p, n0 + s, n_iter, cone);
        const int last = nx + ROW_LAG * (kk - 1);
        for (int w = 0; w <= last; w++) {
            if (r > 0) wait_post(&posts[r - 1], q * stride + w + 1);
            else if (q > 0) wait_post(&posts[m - 1], (q - 1) * stride + MIN(w + ROW_LAG * (k - 1) + 1, last_full) + 1);
            for (int s = s0; s < s1; s++) {
                const int i = w - ROW_LAG * s;
                if (i >= 0 && i <= nx) step_row(g, p, &c[s], n0 + s, n_iter, i);
            }
            __atomic_store_n(&posts[r].done, q * stride + w + 1, __ATOMIC_RELEASE);
        }
    }
}

/* Floats in this build's widest vector register: 16 where the compiler targets AVX-512
 * (-march=native on such a CPU), else 8. The library picks 16 lanes from it (native/__init__.py). */
int acgpr_fdtd2d_lanes_vector_floats(void) {
#if defined(__AVX512F__)
    return 16;
#else
    return 8;
#endif
}

/* n zeroed posts on their own cache lines (free with free_posts). */
static Post *aligned_posts(int n) {
    void *raw = calloc((size_t)n + 2, sizeof(Post));
    if (!raw) return NULL;
    Post *posts = (Post *)(((uintptr_t)raw + 64 + 63) & ~(uintptr_t)63); /* one line of room for the pointer */
    ((void **)posts)[-1] = raw;
    return posts;
}

static void free_posts(Post *posts) {
    if (posts) free(((void **)posts)[-1]);
}

/* Group gi's probes (idle lanes repeat lane 0's, with no source and no output) and Lanes. */
static int group_of(int gi, const int32_t *group_start, int nx, int ny, int n_iter, const int32_t *model_index,
                    const float *ca, const float *cb, const float *cbx, const float *cby, float dbx, float dby,
                    float db, int P, const float *e0eqt2, const float *eqt, const float *zt, int T, const float *pml,
                    const int32_t *src, const int32_t *rx, const float *src_values, float inv_dx, float inv_dy,
                    float *out, Probes *p, Lanes *g) {
    const size_t N = (size_t)(nx + 1) * (size_t)(ny + 1);
    const int b0 = group_start[gi], nb = group_start[gi + 1] - b0;
    if (nb < 1 || nb > LANES) return 1; /* a malformed group: refused */
    const size_t m = (size_t)model_index[b0];
    memset(p, 0, sizeof *p);
    p->si_lo = p->ri_lo = nx + 1;
    p->si_hi = p->ri_hi = -1;
    for (int l = 0; l < LANES && l < nb; l++) {
        const int b = b0 + l;
        p->si[l] = src[2 * b]; p->sj[l] = src[2 * b + 1];
        p->ri[l] = rx[2 * b]; p->rj[l] = rx[2 * b + 1];
        p->src[l] = src_values + (size_t)b * n_iter;
        p->out[l] = out + (size_t)b * 3 * n_iter;
        p->si_lo = MIN(p->si_lo, p->si[l]); p->si_hi = MAX(p->si_hi, p->si[l]);
        p->ri_lo = MIN(p->ri_lo, p->ri[l]); p->ri_hi = MAX(p->ri_hi, p->ri[l]);
    }
    for (int l = nb; l < LANES; l++) {
        p->si[l] = p->si[0]; p->sj[l] = p->sj[0]; p->ri[l] = p->ri[0]; p->rj[l] = p->rj[0];
    }
    Lanes v = {nx, ny, P, T, ca + m * N, cb + m * N, P > 0 ? zt + m * (size_t)P * N : NULL,
               e0eqt2, eqt, pml + m * 32 * (size_t)T, cbx + m * N, cby + m * N, dbx, dby, db, inv_dx, inv_dy,
               NULL, NULL, NULL, NULL, {{NULL, NULL}, {NULL, NULL}}, {{NULL, NULL}, {NULL, NULL}}, NULL, NULL};
    *g = v;
    return 0;
}

/* threads: the team (0: OpenMP's default). With at least two threads per group the team splits
 * into one crew per group whose members share its sweeps (sweep_member); else one thread per
 * group at a time. Returns the groups refused or out of memory (0: all ran). */
int acgpr_fdtd2d_lanes_run(int G, const int32_t *group_start, int nx, int ny, int n_iter,
                           const int32_t *model_index, const float *ca, const float *cb,
                           const float *cbx, const float *cby, float dbx, float dby, float db, int P, const float *e0eqt2,
                           const float *eqt, const float *zt, int T, const float *pml,
                           const int32_t *src, const int32_t *rx, const float *src_values,
                           float inv_dx, float inv_dy, int cone, int depth, int threads, float *out) {
    int failures = 0;
    if (T < 0 || 2 * T >= MIN(nx, ny)) return G; /* the spans assume slabs that do not meet */
    if (G < 1) return 0;
    const int team = threads > 0 ? threads : omp_get_max_threads();
    /* crews only where the runtime will give the whole team (not nested, no dynamic teams), of
     * at most one member per step of a sweep (a member without steps would only relay posts) */
    const int crew = team >= 2 * G && !omp_in_parallel() && !omp_get_dynamic() ? MIN(team / G, MAX(1, MIN(depth, 64))) : 1;
#define GROUP(gi, p, g) group_of((gi), group_start, nx, ny, n_iter, model_index, ca, cb, cbx, cby, dbx, dby, db, P, \
                                 e0eqt2, eqt, zt, T, pml, src, rx, src_values, inv_dx, inv_dy, out, (p), (g))
    if (crew > 1) {
        Probes *probes = calloc((size_t)G, sizeof *probes);
        Lanes *lanes = calloc((size_t)G, sizeof *lanes);
        Buffers *buffers = calloc((size_t)G, sizeof *buffers);
        Post *posts = aligned_posts(G * crew);
        int *ok = calloc((size_t)G, sizeof *ok);
        if (!probes || !lanes || !buffers || !posts || !ok) {
            free(probes); free(lanes); free(buffers); free(ok); free_posts(posts);
            return G;
        }
#pragma omp parallel num_threads(G * crew) reduction(+ : failures)
        {
#ifdef __SSE__
            const unsigned int saved_csr = _mm_getcsr();
            _mm_setcsr(saved_csr | 0x8040); /* flush-to-zero and denormals-are-zero, as fdtd2d.c */
#endif
            const int tid = omp_get_thread_num(), gi = tid / crew, r = tid % crew;
            if (omp_get_num_threads() != G * crew) { /* the runtime gave another team: one thread runs them all */
                for (int h = 0; h < G && tid == 0; h++) {
                    Probes p;
                    Lanes g;
                    failures += GROUP(h, &p, &g) ? 1 : run_group(g, &p, n_iter, cone, depth);
                }
            } else {
                if (r == 0) {
                    ok[gi] = !GROUP(gi, &probes[gi], &lanes[gi]) && !alloc_group(&lanes[gi], &buffers[gi]);
                    failures += !ok[gi];
                }
#pragma omp barrier
                if (ok[gi]) sweep_member(&lanes[gi], &probes[gi], n_iter, cone, depth, posts + gi * crew, r, crew);
#pragma omp barrier
                if (r == 0 && ok[gi]) free_group(&buffers[gi]);
            }
#ifdef __SSE__
            _mm_setcsr(saved_csr);
#endif
        }
        free(probes); free(lanes); free(buffers); free(ok); free_posts(posts);
        return failures;
    }
#pragma omp parallel num_threads(team) reduction(+ : failures)
    {
#ifdef __SSE__
        const unsigned int saved_csr = _mm_getcsr();
        _mm_setcsr(saved_csr | 0x8040); /* flush-to-zero and denormals-are-zero, as fdtd2d.c */
#endif
#pragma omp for schedule(dynamic, 1)
        for (int gi = 0; gi < G; gi++) {
            Probes p;
            Lanes g;
            if (GROUP(gi, &p, &g)) { failures += 1; continue; }
            failures += run_group(g, &p, n_iter, cone, depth);
        }
#ifdef __SSE__
        _mm_setcsr(saved_csr);
#endif
    }
#undef GROUP
    return failures;
}
