/*
 * Compiled kernels of the offline DP (paper Sec. 3, eq. (3)), built by setup.py as
 * tracker_planner.offline._ckernel.  Python falls back to numba/numpy when it is missing
 * (tracker_planner/offline/kernel.py), so everything here mirrors a Python function:
 *
 *   backup      kernel._backup_rows (numba): L*_k and the minimising action per node
 *   evaluate    kernel._evaluate_rows: L*_k again from the stored policy, bit for bit
 *   stage_cost  _Backward.stage_cost: l_v per node from the packed V_k bits
 *   winding     raster.winding_numbers: winding numbers of polygon edges at the nodes
 *
 * Arguments are C-contiguous buffers (the caller checks dtypes and shapes).  Floating
 * point follows the Python versions operation by operation; setup.py compiles with
 * -ffp-contract=off so no multiply-add is fused, which keeps backup and evaluate equal
 * bit for bit.  The backup works on vector chunks of a row (GCC vector extensions,
 * no branch: blend on a compare); on x86-64 an AVX-512 or AVX2 clone is chosen at load
 * time when the CPU has it.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__) && defined(__x86_64__) && !defined(NO_X86_TARGETS)
#define HAVE_X86_TARGETS 1
#else
#define HAVE_X86_TARGETS 0
#endif

/* ------------------------------------------------------------------ buffers */

typedef struct {
    Py_buffer view[16];
    int n;
} Views;

static void release(Views *v)
{
    for (int i = 0; i < v->n; i++)
        PyBuffer_Release(&v->view[i]);
    v->n = 0;
}

/* Get a C-contiguous buffer of at least need bytes. */
static void *get(Views *v, PyObject *obj, Py_ssize_t need, int writable, const char *name)
{
    Py_buffer *b = &v->view[v->n];
    int flags = PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, b, flags) < 0)
        return NULL;
    v->n++;
    if (b->len < need) {
        PyErr_Format(PyExc_ValueError, "%s: buffer of %zd bytes, need %zd", name, b->len,
                     need);
        return NULL;
    }
    return b->buf;
}

/* ------------------------------------------------------------------ padding */

/*
 * The padded copy of L*_{k+1}: pad cells on every side replicating the border (clamped
 * lookup, as np.pad mode 'edge'), plus EXTRA columns on the right so that whole vector
 * chunks may read past the last node (those lanes are computed and thrown away).
 */
#define EXTRA 32
/* 32 blocked bits of a row, little-endian, from 4 bytes */
#define WORD32(p) ((uint32_t)(p)[0] | ((uint32_t)(p)[1] << 8) | ((uint32_t)(p)[2] << 16)      \
                   | ((uint32_t)(p)[3] << 24))
#define PX(nx, pad) ((nx) + 2 * (pad) + EXTRA)

#define DEFINE_PAD(T, NAME)                                                              \
    static void NAME(const T *src, Py_ssize_t ny, Py_ssize_t nx, Py_ssize_t pad, T *dst)  \
    {                                                                                    \
        Py_ssize_t px = PX(nx, pad);                                                     \
        for (Py_ssize_t r = 0; r < ny + 2 * pad; r++) {                                  \
            Py_ssize_t sr = r < pad ? 0 : (r - pad >= ny ? ny - 1 : r - pad);            \
            const T *s = src + sr * nx;                                                  \
            T *d = dst + r * px;                                                         \
            for (Py_ssize_t c = 0; c < pad; c++)                                         \
                d[c] = s[0];                                                             \
            memcpy(d + pad, s, (size_t)nx * sizeof(T));                                  \
            for (Py_ssize_t c = pad + nx; c < px; c++)                                   \
                d[c] = s[nx - 1];                                                        \
        }                                                                                \
    }

DEFINE_PAD(float, pad_f32)
DEFINE_PAD(double, pad_f64)

/* ------------------------------------------------------------------ backup */

/*
 * Vectors of 64 bytes (GCC/clang vector extensions): 16 float32 or 8 float64 lanes,
 * lowered to AVX-512, AVX2 or SSE2 registers by the clone chosen at load time.  One
 * chunk of L adjacent nodes of a row keeps its running minimum and argmin in registers
 * while all actions are tried (rows outer, actions inner).  Blocked (action, node) pairs
 * come as one bit per node (little-endian 32-bit words per row) and mask the compare.
 */
#define VTYPES(BYTES)                                                                    \
    typedef float vf32_##BYTES __attribute__((vector_size(BYTES)));                       \
    typedef int32_t vi32_##BYTES __attribute__((vector_size(BYTES)));                     \
    typedef double vf64_##BYTES __attribute__((vector_size(BYTES)));                      \
    typedef int64_t vi64_##BYTES __attribute__((vector_size(BYTES)));
VTYPES(16)
VTYPES(32)
VTYPES(64)

/*
 * One action on one chunk of CL nodes (CL / L vectors of L lanes) of two rows at once:
 * rows iy and iy + 1 share the padded row between them, so six loads serve both.  For
 * each row x0..x3 are its four stencil nodes, EXPR the successor's value; a lane takes the
 * action when it is strictly better (the first action wins ties) and not blocked.
 */
#define CHUNK_STEP(T, VT, VI, I, L, CL, EXPR)                                            \
    for (int u = 0; u < CL / L; u++) {                                                   \
        VT q0, q1, q2, q3, q4, q5;                                                       \
        memcpy(&q0, p0 + u * L, sizeof q0);                                              \
        memcpy(&q1, p0 + u * L + 1, sizeof q1);                                          \
        memcpy(&q2, p1 + u * L, sizeof q2);                                              \
        memcpy(&q3, p1 + u * L + 1, sizeof q3);                                          \
        memcpy(&q4, p2 + u * L, sizeof q4);                                              \
        memcpy(&q5, p2 + u * L + 1, sizeof q5);                                          \
        {                                                                                \
            VT x0 = q0, x1 = q1, x2 = q2, x3 = q3;                                       \
            (void)x1;                                                                    \
            (void)x2;                                                                    \
            (void)x3;                                                                    \
            VT v = EXPR;                                                                 \
            VI blocked = ((VI){} + (I)(word0 >> (u * L))) & lane_bit;                    \
            VI better = (VI)(v < best[0][u]) & (blocked == 0);                           \
            best[0][u] = (VT)(((VI)v & better) | ((VI)best[0][u] & ~better));            \
            arg[0][u] = (ai & better) | (arg[0][u] & ~better);                           \
        }                                                                                \
        {                                                                                \
            VT x0 = q2, x1 = q3, x2 = q4, x3 = q5;                                       \
            (void)x1;                                                                    \
            (void)x2;                                                                    \
            (void)x3;                                                                    \
            VT v = EXPR;                                                                 \
            VI blocked = ((VI){} + (I)(word1 >> (u * L))) & lane_bit;                    \
            VI better = (VI)(v < best[1][u]) & (blocked == 0);                           \
            best[1][u] = (VT)(((VI)v & better) | ((VI)best[1][u] & ~better));            \
            arg[1][u] = (ai & better) | (arg[1][u] & ~better);                           \
        }                                                                                \
    }

/*
 * One action a on one chunk of the row pair: p0/p1/p2 the three padded rows its stencils
 * read, WORD0/WORD1 the chunk's blocked bits for the action in each row (the constant 0
 * on chunks where no action is blocked, so the mask folds away), EXPR its value.
 */
#define ACTION_BODY(T, VT, VI, I, L, CL, WORD0, WORD1, EXPR)                             \
    {                                                                                    \
        const T *p0 = row0 + off[a] + c;                                                 \
        const T *p1 = p0 + px;                                                           \
        const T *p2 = p1 + px;                                                           \
        const uint8_t *wb = bits + (a * ny + iy) * nbw + (c / 32) * 4;                    \
        const I word0 = WORD0;                                                           \
        const I word1 = WORD1;                                                           \
        const T ca = cost[a], w0 = w[4 * a], w1 = w[4 * a + 1], w2 = w[4 * a + 2],        \
                w3 = w[4 * a + 3];                                                       \
        const VI ai = (VI){} + (I)a;                                                     \
        (void)wb;                                                                        \
        (void)w0;                                                                        \
        (void)w1;                                                                        \
        (void)w2;                                                                        \
        (void)w3;                                                                        \
        CHUNK_STEP(T, VT, VI, I, L, CL, EXPR);                                           \
    }

/*
 * All actions on one chunk, in index order (so the first action wins ties), as runs of
 * actions with the same stencil kind (no switch per action).
 */
#define ACTION_LOOP(T, VT, VI, I, L, CL, WORD0, WORD1)                                   \
    for (Py_ssize_t r = 0; r < n_runs; r++) {                                            \
        const Py_ssize_t a_end = run_start[r + 1];                                       \
        switch (kind[run_start[r]]) {                                                    \
        case 0:                                                                          \
            for (Py_ssize_t a = run_start[r]; a < a_end; a++)                            \
                ACTION_BODY(T, VT, VI, I, L, CL, WORD0, WORD1, ca + x0)                  \
            break;                                                                       \
        case 1:                                                                          \
            for (Py_ssize_t a = run_start[r]; a < a_end; a++)                            \
                ACTION_BODY(T, VT, VI, I, L, CL, WORD0, WORD1, ca + w0 * x0 + w1 * x1)   \
            break;                                                                       \
        case 2:                                                                          \
            for (Py_ssize_t a = run_start[r]; a < a_end; a++)                            \
                ACTION_BODY(T, VT, VI, I, L, CL, WORD0, WORD1, ca + w0 * x0 + w2 * x2)   \
            break;                                                                       \
        default:                                                                         \
            for (Py_ssize_t a = run_start[r]; a < a_end; a++)                            \
                ACTION_BODY(T, VT, VI, I, L, CL, WORD0, WORD1,                           \
                            ca + w0 * x0 + w1 * x1 + w2 * x2 + w3 * x3)                  \
            break;                                                                       \
        }                                                                                \
    }

#define CHUNK_MASK(CL) (CL >= 32 ? ~(uint32_t)0 : (((uint32_t)1 << (CL % 32)) - 1))

/*
 * Rows are processed in pairs (iy, iy + 1); a last odd row pairs with a dummy row whose
 * results are dropped (it reads padded rows that exist and blocked bits of 0).
 */
#define DEFINE_BACKUP(T, VT, VI, I, L, CL, P, NAME, ATTR)                                 \
    ATTR static void NAME(const T *padded, Py_ssize_t ny, Py_ssize_t nx,                  \
                          Py_ssize_t pad, Py_ssize_t n_act, const int64_t *fy,            \
                          const int64_t *fx, const T *w, const int64_t *kind,             \
                          const T *cost, const uint8_t *bits,                             \
                          const uint8_t *any_bits, Py_ssize_t nbw,                        \
                          const Py_ssize_t *off, const Py_ssize_t *run_start,             \
                          Py_ssize_t n_runs,                                              \
                          const T *stage, const uint8_t *packed, int32_t *count,          \
                          T *rowbuf, T *out, P *policy, P none)                           \
    {                                                                                    \
        Py_ssize_t px = PX(nx, pad);                                                     \
        VI lane_bit;                                                                     \
        for (int i = 0; i < L; i++)                                                      \
            lane_bit[i] = (I)1 << i;                                                     \
        for (Py_ssize_t iy = 0; iy < ny; iy += 2) {                                      \
            const int nr = iy + 1 < ny ? 2 : 1;                                          \
            const T *srow[2];                                                            \
            T *orow[2];                                                                  \
            P *prow[2];                                                                  \
            Py_ssize_t lo[2] = {nx, nx}, hi[2] = {0, 0};                                 \
            for (int q = 0; q < nr; q++) {                                               \
                Py_ssize_t y = iy + q;                                                   \
                /* the row's stage cost in a buffer padded with +inf, so whole vector */ \
                /* chunks can be read; from the V_k bits: 0 where visible, else stage */  \
                const T *st = stage + y * nx;                                            \
                T *rb = rowbuf + q * (nx + EXTRA);                                       \
                if (packed) {                                                            \
                    const uint8_t *pr = packed + y * ((nx + 7) / 8);                     \
                    int32_t *cn = count ? count + y * nx : NULL;                         \
                    for (Py_ssize_t k8 = 0; k8 < nx; k8 += 8) {                          \
                        unsigned byte = pr[k8 >> 3];                                     \
                        Py_ssize_t kn = nx - k8 < 8 ? nx - k8 : 8;                       \
                        for (Py_ssize_t i = 0; i < kn; i++) {                            \
                            int bit = (byte >> (7 - i)) & 1;                             \
                            rb[k8 + i] = bit ? (T)0 : st[k8 + i];                        \
                            if (cn)                                                      \
                                cn[k8 + i] += bit;                                       \
                        }                                                                \
                    }                                                                    \
                } else {                                                                 \
                    memcpy(rb, st, (size_t)nx * sizeof(T));                              \
                }                                                                        \
                for (Py_ssize_t ix = nx; ix < nx + EXTRA; ix++)                          \
                    rb[ix] = (T)INFINITY;                                                \
                srow[q] = rb;                                                            \
                orow[q] = out + y * nx;                                                  \
                prow[q] = policy + y * nx;                                               \
                /* only the span of nodes with a finite stage cost can end finite */     \
                Py_ssize_t l = 0, h = nx;                                                \
                while (l < nx && !(srow[q][l] < (T)INFINITY))                            \
                    l++;                                                                 \
                while (h > l && !(srow[q][h - 1] < (T)INFINITY))                         \
                    h--;                                                                 \
                for (Py_ssize_t ix = 0; ix < l; ix++) {                                  \
                    orow[q][ix] = (T)INFINITY;                                           \
                    prow[q][ix] = none;                                                  \
                }                                                                        \
                for (Py_ssize_t ix = h; ix < nx; ix++) {                                 \
                    orow[q][ix] = (T)INFINITY;                                           \
                    prow[q][ix] = none;                                                  \
                }                                                                        \
                lo[q] = l;                                                               \
                hi[q] = h;                                                               \
            }                                                                            \
            if (nr == 1) {                                                               \
                /* the dummy row: all +inf, so it never counts as finite */              \
                T *rb = rowbuf + (nx + EXTRA);                                           \
                for (Py_ssize_t ix = 0; ix < nx + EXTRA; ix++)                           \
                    rb[ix] = (T)INFINITY;                                                \
                srow[1] = rb;                                                            \
            }                                                                            \
            Py_ssize_t LO = lo[0] < lo[1] ? lo[0] : lo[1];                               \
            Py_ssize_t HI = hi[0] > hi[1] ? hi[0] : hi[1];                               \
            const T *row0 = padded + iy * px;                                            \
            for (Py_ssize_t c = LO - LO % CL; c < HI; c += CL) {                         \
                /* chunks with no finite stage cost (inside obstacles) end +inf */       \
                /* (the buffers are +inf outside each row's span and past nx) */        \
                Py_ssize_t j0[2], j1[2];                                                 \
                int any_finite[2] = {0, 0};                                              \
                for (int q = 0; q < 2; q++) {                                            \
                    j0[q] = c < lo[q] ? lo[q] : c;                                       \
                    j1[q] = c + CL < hi[q] ? c + CL : hi[q];                             \
                    VI fin = (VI){};                                                     \
                    for (int u = 0; u < CL / L; u++) {                                   \
                        VT sv;                                                           \
                        memcpy(&sv, srow[q] + c + u * L, sizeof sv);                     \
                        fin |= (VI)(sv < (T)INFINITY);                                   \
                    }                                                                    \
                    for (int i = 0; i < L; i++)                                          \
                        any_finite[q] |= fin[i] != 0;                                    \
                }                                                                        \
                if (!any_finite[0] && !any_finite[1]) {                                  \
                    for (int q = 0; q < nr; q++) {                                       \
                        for (Py_ssize_t j = j0[q]; j < j1[q]; j++) {                     \
                            orow[q][j] = (T)INFINITY;                                    \
                            prow[q][j] = none;                                           \
                        }                                                                \
                    }                                                                    \
                    continue;                                                            \
                }                                                                        \
                VT best[2][CL / L];                                                      \
                VI arg[2][CL / L];                                                       \
                for (int u = 0; u < CL / L; u++) {                                       \
                    best[0][u] = best[1][u] = (VT){} + (T)INFINITY;                      \
                    arg[0][u] = arg[1][u] = (VI){};                                      \
                }                                                                        \
                const uint8_t *ab = any_bits + iy * nbw + (c / 32) * 4;                  \
                uint32_t any0 = (WORD32(ab) >> (c % 32)) & CHUNK_MASK(CL);               \
                uint32_t any1 = nr == 2 ? (WORD32(ab + nbw) >> (c % 32)) & CHUNK_MASK(CL) \
                                        : 0;                                             \
                if (any0 | any1) {                                                       \
                    ACTION_LOOP(T, VT, VI, I, L, CL, (I)(WORD32(wb) >> (c % 32)),        \
                                nr == 2 ? (I)(WORD32(wb + nbw) >> (c % 32)) : (I)0)       \
                } else {                                                                 \
                    ACTION_LOOP(T, VT, VI, I, L, CL, (I)0, (I)0)                         \
                }                                                                        \
                for (int q = 0; q < nr; q++) {                                           \
                    if (any_finite[q] && c + CL <= nx) {                                 \
                        /* whole chunk: L*_k = stage + best, +inf (and no action) off */  \
                        /* the row's span, where the stage cost is +inf */                \
                        typedef P VP __attribute__((vector_size(L * sizeof(P))));        \
                        for (int u = 0; u < CL / L; u++) {                               \
                            VT sv, ov;                                                   \
                            memcpy(&sv, srow[q] + c + u * L, sizeof sv);                 \
                            ov = sv + best[q][u];                                        \
                            VI fin = (VI)(ov < (T)INFINITY);                             \
                            VI pa = (arg[q][u] & fin) | (((VI){} + (I)none) & ~fin);     \
                            VP pv = __builtin_convertvector(pa, VP);                     \
                            memcpy(orow[q] + c + u * L, &ov, sizeof ov);                 \
                            memcpy(prow[q] + c + u * L, &pv, sizeof pv);                 \
                        }                                                                \
                        continue;                                                        \
                    }                                                                    \
                    for (Py_ssize_t j = j0[q]; j < j1[q]; j++) {                         \
                        T bj = best[q][(j - c) / L][(j - c) % L];                        \
                        if (!any_finite[q]) {                                            \
                            orow[q][j] = (T)INFINITY;                                    \
                            prow[q][j] = none;                                           \
                            continue;                                                    \
                        }                                                                \
                        orow[q][j] = srow[q][j] + bj;                                    \
                        prow[q][j] = bj < (T)INFINITY ? (P)arg[q][(j - c) / L][(j - c) % L] \
                                                      : none;                            \
                    }                                                                    \
                }                                                                        \
            }                                                                            \
        }                                                                                \
    }

/* one version per vector width: generic vectors wider than the registers are slow */
#define DEFINE_BACKUPS(BYTES, SUFFIX, ATTR, CLF, CLD)                                      \
    DEFINE_BACKUP(float, vf32_##BYTES, vi32_##BYTES, int32_t, (BYTES / 4), CLF, uint8_t,     \
                  backup_f32_u8_##SUFFIX, ATTR)                                           \
    DEFINE_BACKUP(float, vf32_##BYTES, vi32_##BYTES, int32_t, (BYTES / 4), CLF, uint16_t,    \
                  backup_f32_u16_##SUFFIX, ATTR)                                          \
    DEFINE_BACKUP(double, vf64_##BYTES, vi64_##BYTES, int64_t, (BYTES / 8), CLD, uint8_t,    \
                  backup_f64_u8_##SUFFIX, ATTR)                                           \
    DEFINE_BACKUP(double, vf64_##BYTES, vi64_##BYTES, int64_t, (BYTES / 8), CLD, uint16_t,   \
                  backup_f64_u16_##SUFFIX, ATTR)

/* chunks of two vectors (four of 16 bytes) give the compare-blend chains some overlap */
DEFINE_BACKUPS(16, v16, , 16, 8)
#if HAVE_X86_TARGETS
DEFINE_BACKUPS(32, v32, __attribute__((target("avx2"))), 16, 8)
DEFINE_BACKUPS(64, v64, __attribute__((target("avx512f"))), 32, 16)
#endif

/* the widest version the CPU runs: 0 16-byte, 1 AVX2, 2 AVX-512F vectors */
static int level = -1;

static int vector_level(void)
{
#if HAVE_X86_TARGETS
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx512f"))
        return 2;
    if (__builtin_cpu_supports("avx2"))
        return 1;
#endif
    return 0;
}

/* ------------------------------------------------------------------ evaluate */

/*
 * Branch-free per node (the action, hence the stencil kind, changes from node to node):
 * every kind is evaluated as ((((c + w0 x0) + [w1 x1]) + [w2 x2]) + [w3 x3]) where a
 * bracket is selected, or an exact + 0, which is the backup's sum for that kind.
 */
#define DEFINE_EVAL(T, P, NAME)                                                           \
    static void NAME(const T *padded, Py_ssize_t ny, Py_ssize_t nx, Py_ssize_t pad,       \
                     const Py_ssize_t *off, const T *w, const int64_t *kind,              \
                     const T *cost, const P *policy, const T *stage,                      \
                     const uint8_t *packed, T *out, P none, Py_ssize_t r0, Py_ssize_t r1, \
                     Py_ssize_t c0, Py_ssize_t c1)                                        \
    {                                                                                    \
        Py_ssize_t px = PX(nx, pad), nb = (nx + 7) / 8;                                  \
        for (Py_ssize_t iy = 0; iy < ny; iy++) {                                         \
            if (iy < r0 || iy >= r1) {                                                   \
                for (Py_ssize_t ix = 0; ix < nx; ix++)                                   \
                    out[iy * nx + ix] = (T)INFINITY;                                     \
                continue;                                                                \
            }                                                                            \
            for (Py_ssize_t ix = 0; ix < c0; ix++)                                       \
                out[iy * nx + ix] = (T)INFINITY;                                         \
            for (Py_ssize_t ix = c1; ix < nx; ix++)                                      \
                out[iy * nx + ix] = (T)INFINITY;                                         \
            const T *row0 = padded + iy * px;                                            \
            const uint8_t *prow = packed ? packed + iy * nb : NULL;                      \
            for (Py_ssize_t ix = c0; ix < c1; ix++) {                                    \
                P a = policy[iy * nx + ix];                                              \
                int is_none = a == none;                                                 \
                Py_ssize_t b = is_none ? 0 : a;                                          \
                const T *p0 = row0 + off[b] + ix;                                        \
                const T *p1 = p0 + px;                                                   \
                const T *wb = w + 4 * b;                                                 \
                int k = (int)kind[b];                                                    \
                T t1 = wb[1] * p0[1], t2 = wb[2] * p1[0], t3 = wb[3] * p1[1];            \
                T v = cost[b] + wb[0] * p0[0];                                           \
                v = v + ((k & 1) ? t1 : (T)0);                                           \
                v = v + ((k & 2) ? t2 : (T)0);                                           \
                v = v + (k == 3 ? t3 : (T)0);                                            \
                T sc = stage[iy * nx + ix];                                              \
                if (prow)                                                                \
                    sc = (prow[ix >> 3] >> (7 - (ix & 7))) & 1 ? (T)0 : sc;              \
                T r = sc + v;                                                            \
                out[iy * nx + ix] = is_none ? (T)INFINITY : r;                           \
            }                                                                            \
        }                                                                                \
    }

DEFINE_EVAL(float, uint8_t, eval_f32_u8)
DEFINE_EVAL(float, uint16_t, eval_f32_u16)
DEFINE_EVAL(double, uint8_t, eval_f64_u8)
DEFINE_EVAL(double, uint16_t, eval_f64_u16)

/* ------------------------------------------------------------------ Python API */

static const char backup_doc[] =
    "backup(next, ny, nx, pad, fy, fx, w, kind, cost, bits, any_bits, stage, out, policy,\n"
    "       scratch, fsize, psize)\n\n"
    "Write L*_k to out and the minimising action to policy (see kernel._backup_rows).\n"
    "fsize 4 (float32) or 8 (float64) is the item size of next, w, cost, stage, out and\n"
    "scratch ((ny + 2 pad) * (nx + 2 pad + 32) items, overwritten with the padded next);\n"
    "psize 1 or 2 that of policy.  fy, fx, kind (A,) are int64, w (A, 4); bits (A, ny,\n"
    "4 * ceil(nx / 32)) uint8 has bit ix (little-endian) set where action a is blocked,\n"
    "any_bits (ny, 4 * ceil(nx / 32)) their OR over the actions.  With packed (the V_k\n"
    "bits, np.packbits order) stage is the cost off V_k and the stage cost is 0 on it;\n"
    "count (int32 (ny, nx), needs packed) then gets +1 at the visible nodes.";

static PyObject *py_backup(PyObject *self, PyObject *args)
{
    PyObject *o[14];
    Py_ssize_t ny, nx, pad, fsize, psize;
    o[12] = o[13] = Py_None;
    if (!PyArg_ParseTuple(args, "OnnnOOOOOOOOOOOnn|OO", &o[0], &ny, &nx, &pad, &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[11], &o[7], &o[8], &o[9], &o[10],
                          &fsize, &psize, &o[12], &o[13]))
        return NULL;
    if ((fsize != 4 && fsize != 8) || (psize != 1 && psize != 2) || ny <= 0 || nx <= 0
        || pad < 1) {
        PyErr_SetString(PyExc_ValueError, "backup: bad sizes");
        return NULL;
    }
    Views v = {.n = 0};
    Py_ssize_t cells = ny * nx, pcells = (ny + 2 * pad) * PX(nx, pad);
    Py_ssize_t nbw = 4 * ((nx + 31) / 32);
    const void *next = get(&v, o[0], cells * fsize, 0, "next");
    const int64_t *fy = next ? get(&v, o[1], 0, 0, "fy") : NULL;
    Py_ssize_t n_act = fy ? v.view[v.n - 1].len / 8 : 0;
    const int64_t *fx = fy ? get(&v, o[2], n_act * 8, 0, "fx") : NULL;
    const void *w = fx ? get(&v, o[3], n_act * 4 * fsize, 0, "w") : NULL;
    const int64_t *kind = w ? get(&v, o[4], n_act * 8, 0, "kind") : NULL;
    const void *cost = kind ? get(&v, o[5], n_act * fsize, 0, "cost") : NULL;
    const uint8_t *bits = cost ? get(&v, o[6], n_act * ny * nbw, 0, "bits") : NULL;
    const uint8_t *any_bits = bits ? get(&v, o[11], ny * nbw, 0, "any_bits") : NULL;
    const void *stage = any_bits ? get(&v, o[7], cells * fsize, 0, "stage") : NULL;
    void *out = stage ? get(&v, o[8], cells * fsize, 1, "out") : NULL;
    void *policy = out ? get(&v, o[9], cells * psize, 1, "policy") : NULL;
    void *scratch = policy ? get(&v, o[10], pcells * fsize, 1, "scratch") : NULL;
    const uint8_t *packed = NULL;
    int32_t *count = NULL;
    if (scratch && o[12] != Py_None)
        packed = get(&v, o[12], ny * ((nx + 7) / 8), 0, "packed");
    if (scratch && o[13] != Py_None)
        count = get(&v, o[13], cells * 4, 1, "count");
    if (!scratch || (o[12] != Py_None && !packed) || (o[13] != Py_None && !count)) {
        release(&v);
        return NULL;
    }
    if (count && !packed) {
        PyErr_SetString(PyExc_ValueError, "backup: count needs packed");
        release(&v);
        return NULL;
    }
    if (n_act >= (psize == 1 ? UINT8_MAX : UINT16_MAX)) {
        PyErr_SetString(PyExc_ValueError, "backup: too many actions for the policy type");
        release(&v);
        return NULL;
    }
    for (Py_ssize_t a = 0; a < n_act; a++) {
        if (llabs(fy[a]) > pad - 2 || llabs(fx[a]) > pad - 2) {
            PyErr_SetString(PyExc_ValueError, "backup: shift beyond the padding");
            release(&v);
            return NULL;
        }
    }
    /* per action the offset of its stencil's first node; runs of equal stencil kinds */
    Py_ssize_t *off = malloc(sizeof(Py_ssize_t) * (size_t)(2 * n_act + 2));
    void *rowbuf = malloc((size_t)fsize * (size_t)(2 * (nx + EXTRA)));
    if (!off || !rowbuf) {
        free(off);
        free(rowbuf);
        release(&v);
        return PyErr_NoMemory();
    }
    Py_ssize_t *run_start = off + n_act, n_runs = 0;
    for (Py_ssize_t a = 0; a < n_act; a++) {
        off[a] = (pad + fy[a]) * PX(nx, pad) + pad + fx[a];
        if (kind[a] < 0 || kind[a] > 3) {
            free(off);
            free(rowbuf);
            release(&v);
            PyErr_SetString(PyExc_ValueError, "backup: kind must be 0..3");
            return NULL;
        }
        if (a == 0 || kind[a] != kind[a - 1])
            run_start[n_runs++] = a;
    }
    run_start[n_runs] = n_act;
#define CALL_BACKUP(SUFFIX)                                                             \
    do {                                                                                \
        if (fsize == 4 && psize == 1)                                                   \
            backup_f32_u8_##SUFFIX(scratch, ny, nx, pad, n_act, fy, fx, w, kind, cost,    \
                                   bits, any_bits, nbw, off, run_start, n_runs, stage, packed, count, rowbuf, out, policy, UINT8_MAX);           \
        else if (fsize == 4)                                                            \
            backup_f32_u16_##SUFFIX(scratch, ny, nx, pad, n_act, fy, fx, w, kind, cost,   \
                                    bits, any_bits, nbw, off, run_start, n_runs, stage, packed, count, rowbuf, out, policy, UINT16_MAX);         \
        else if (psize == 1)                                                            \
            backup_f64_u8_##SUFFIX(scratch, ny, nx, pad, n_act, fy, fx, w, kind, cost,    \
                                   bits, any_bits, nbw, off, run_start, n_runs, stage, packed, count, rowbuf, out, policy, UINT8_MAX);           \
        else                                                                            \
            backup_f64_u16_##SUFFIX(scratch, ny, nx, pad, n_act, fy, fx, w, kind, cost,   \
                                    bits, any_bits, nbw, off, run_start, n_runs, stage, packed, count, rowbuf, out, policy, UINT16_MAX);         \
    } while (0)
    Py_BEGIN_ALLOW_THREADS
    if (fsize == 4)
        pad_f32(next, ny, nx, pad, scratch);
    else
        pad_f64(next, ny, nx, pad, scratch);
#if HAVE_X86_TARGETS
    if (level == 2)
        CALL_BACKUP(v64);
    else if (level == 1)
        CALL_BACKUP(v32);
    else
#endif
        CALL_BACKUP(v16);
    Py_END_ALLOW_THREADS
    free(rowbuf);
    free(off);
    release(&v);
    Py_RETURN_NONE;
}

static const char evaluate_doc[] =
    "evaluate(next, ny, nx, pad, fy, fx, w, kind, cost, policy, stage, packed, out, scratch,\n"
    "         fsize, psize, r0=0, r1=ny, c0=0, c1=nx)\n\n"
    "Write stage + cost_pi + L*_{k+1}(node + d_pi) to out for the stored policy (see\n"
    "kernel._evaluate_rows) on the nodes of rows r0..r1-1, columns c0..c1-1, and +inf\n"
    "elsewhere; arguments as for backup.  When packed (V_k bits, np.packbits order) is not\n"
    "None the stage cost is 0 where its bit is set and stage (the unseen cost) elsewhere.";

static PyObject *py_evaluate(PyObject *self, PyObject *args)
{
    PyObject *o[11];
    Py_ssize_t ny, nx, pad, fsize, psize, r0 = 0, r1 = -1, c0 = 0, c1 = -1;
    if (!PyArg_ParseTuple(args, "OnnnOOOOOOOOOOnn|nnnn", &o[0], &ny, &nx, &pad, &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[7], &o[10], &o[8], &o[9], &fsize,
                          &psize, &r0, &r1, &c0, &c1))
        return NULL;
    if (r1 < 0)
        r1 = ny;
    if (c1 < 0)
        c1 = nx;
    if ((fsize != 4 && fsize != 8) || (psize != 1 && psize != 2) || ny <= 0 || nx <= 0
        || pad < 1 || r0 < 0 || r1 > ny || c0 < 0 || c1 > nx) {
        PyErr_SetString(PyExc_ValueError, "evaluate: bad sizes or window");
        return NULL;
    }
    Views v = {.n = 0};
    Py_ssize_t cells = ny * nx, pcells = (ny + 2 * pad) * PX(nx, pad);
    const void *next = get(&v, o[0], cells * fsize, 0, "next");
    const int64_t *fy = next ? get(&v, o[1], 0, 0, "fy") : NULL;
    Py_ssize_t n_act = fy ? v.view[v.n - 1].len / 8 : 0;
    const int64_t *fx = fy ? get(&v, o[2], n_act * 8, 0, "fx") : NULL;
    const void *w = fx ? get(&v, o[3], n_act * 4 * fsize, 0, "w") : NULL;
    const int64_t *kind = w ? get(&v, o[4], n_act * 8, 0, "kind") : NULL;
    const void *cost = kind ? get(&v, o[5], n_act * fsize, 0, "cost") : NULL;
    const void *policy = cost ? get(&v, o[6], cells * psize, 0, "policy") : NULL;
    const void *stage = policy ? get(&v, o[7], cells * fsize, 0, "stage") : NULL;
    const uint8_t *packed = NULL;
    if (stage && o[10] != Py_None)
        packed = get(&v, o[10], ny * ((nx + 7) / 8), 0, "packed");
    void *out = stage && (o[10] == Py_None || packed)
        ? get(&v, o[8], cells * fsize, 1, "out") : NULL;
    void *scratch = out ? get(&v, o[9], pcells * fsize, 1, "scratch") : NULL;
    if (!scratch) {
        release(&v);
        return NULL;
    }
    for (Py_ssize_t a = 0; a < n_act; a++) {
        if (llabs(fy[a]) > pad - 2 || llabs(fx[a]) > pad - 2) {
            PyErr_SetString(PyExc_ValueError, "evaluate: shift beyond the padding");
            release(&v);
            return NULL;
        }
    }
    Py_ssize_t *off = malloc(sizeof(Py_ssize_t) * (size_t)(n_act + 1));
    if (!off) {
        release(&v);
        return PyErr_NoMemory();
    }
    for (Py_ssize_t a = 0; a < n_act; a++)
        off[a] = (pad + fy[a]) * PX(nx, pad) + pad + fx[a];
    /* a policy entry must be an action or the "none" marker */
    Py_ssize_t none = psize == 1 ? UINT8_MAX : UINT16_MAX;
    int bad = 0;
    for (Py_ssize_t iy = r0; iy < r1; iy++) {
        for (Py_ssize_t ix = c0; ix < c1; ix++) {
            Py_ssize_t a = psize == 1 ? ((const uint8_t *)policy)[iy * nx + ix]
                                      : ((const uint16_t *)policy)[iy * nx + ix];
            bad |= a >= n_act && a != none;
        }
    }
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "evaluate: policy entry out of range");
        free(off);
        release(&v);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    if (fsize == 4) {
        pad_f32(next, ny, nx, pad, scratch);
        if (psize == 1)
            eval_f32_u8(scratch, ny, nx, pad, off, w, kind, cost, policy, stage, packed, out,
                        UINT8_MAX, r0, r1, c0, c1);
        else
            eval_f32_u16(scratch, ny, nx, pad, off, w, kind, cost, policy, stage, packed, out,
                        UINT16_MAX, r0, r1, c0, c1);
    } else {
        pad_f64(next, ny, nx, pad, scratch);
        if (psize == 1)
            eval_f64_u8(scratch, ny, nx, pad, off, w, kind, cost, policy, stage, packed, out,
                        UINT8_MAX, r0, r1, c0, c1);
        else
            eval_f64_u16(scratch, ny, nx, pad, off, w, kind, cost, policy, stage, packed, out,
                        UINT16_MAX, r0, r1, c0, c1);
    }
    Py_END_ALLOW_THREADS
    free(off);
    release(&v);
    Py_RETURN_NONE;
}

static const char stage_cost_doc[] =
    "stage_cost(packed, ny, nx, unseen, out, count, fsize)\n\n"
    "out[iy, ix] = 0 where bit ix of packed row iy (np.packbits order) is set, else\n"
    "unseen[iy, ix]; count (int32, or None) gets +1 at the set bits.";

static PyObject *py_stage_cost(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    Py_ssize_t ny, nx, fsize;
    if (!PyArg_ParseTuple(args, "OnnOOOn", &o[0], &ny, &nx, &o[1], &o[2], &o[3], &fsize))
        return NULL;
    if ((fsize != 4 && fsize != 8) || ny <= 0 || nx <= 0) {
        PyErr_SetString(PyExc_ValueError, "stage_cost: bad sizes");
        return NULL;
    }
    Views v = {.n = 0};
    Py_ssize_t nb = (nx + 7) / 8;
    const uint8_t *packed = get(&v, o[0], ny * nb, 0, "packed");
    const char *unseen = packed ? get(&v, o[1], ny * nx * fsize, 0, "unseen") : NULL;
    char *out = unseen ? get(&v, o[2], ny * nx * fsize, 1, "out") : NULL;
    int32_t *count = NULL;
    if (out && o[3] != Py_None)
        count = get(&v, o[3], ny * nx * 4, 1, "count");
    if (!out || (o[3] != Py_None && !count)) {
        release(&v);
        return NULL;
    }
    for (Py_ssize_t iy = 0; iy < ny; iy++) {
        const uint8_t *prow = packed + iy * nb;
        for (Py_ssize_t ix = 0; ix < nx; ix++) {
            int bit = (prow[ix >> 3] >> (7 - (ix & 7))) & 1;
            Py_ssize_t i = iy * nx + ix;
            if (fsize == 4)
                ((float *)out)[i] = bit ? 0.0f : ((const float *)unseen)[i];
            else
                ((double *)out)[i] = bit ? 0.0 : ((const double *)unseen)[i];
            if (count)
                count[i] += bit;
        }
    }
    release(&v);
    Py_RETURN_NONE;
}

static const char winding_doc[] =
    "winding(x0, y0, x1, y1, h, ny, nx, out, amb=None)\n\n"
    "Write to out (int32 (ny, nx)) the winding number of the edges\n"
    "(x0, y0) -> (x1, y1) (float64 arrays) around the nodes ((i + 0.5) h, (j + 0.5) h),\n"
    "exactly as raster.winding_numbers computes it.  amb (uint8 (ny, nx)), if given,\n"
    "gets 1 at nodes within 1e-7 h of an edge (their winding number is a rounding call).";

static PyObject *py_winding(PyObject *self, PyObject *args)
{
    PyObject *o[6];
    double h;
    Py_ssize_t ny, nx;
    o[5] = Py_None;
    if (!PyArg_ParseTuple(args, "OOOOdnnO|O", &o[0], &o[1], &o[2], &o[3], &h, &ny, &nx, &o[4],
                          &o[5]))
        return NULL;
    if (!(h > 0) || ny <= 0 || nx <= 0) {
        PyErr_SetString(PyExc_ValueError, "winding: bad sizes");
        return NULL;
    }
    Views v = {.n = 0};
    const double *x0 = get(&v, o[0], 0, 0, "x0");
    Py_ssize_t n = x0 ? v.view[v.n - 1].len / 8 : 0;
    const double *y0 = x0 ? get(&v, o[1], n * 8, 0, "y0") : NULL;
    const double *x1 = y0 ? get(&v, o[2], n * 8, 0, "x1") : NULL;
    const double *y1 = x1 ? get(&v, o[3], n * 8, 0, "y1") : NULL;
    int32_t *out = y1 ? get(&v, o[4], ny * nx * 4, 1, "out") : NULL;
    uint8_t *amb = NULL;
    if (out && o[5] != Py_None)
        amb = get(&v, o[5], ny * nx, 1, "amb");
    if (!out || (o[5] != Py_None && !amb)) {
        release(&v);
        return NULL;
    }
    int32_t *acc = calloc((size_t)(ny + 1) * (size_t)nx, sizeof(int32_t));
    if (!acc) {
        release(&v);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t e = 0; e < n; e++) {
        double lo = x0[e] < x1[e] ? x0[e] : x1[e], hi = x0[e] < x1[e] ? x1[e] : x0[e];
        /* columns whose centre xc = (i + 0.5) h lies in [lo, hi) */
        double c0 = ceil(lo / h - 0.5), c1 = ceil(hi / h - 0.5);
        c0 = c0 < 0 ? 0 : (c0 > nx ? nx : c0);
        c1 = c1 < 0 ? 0 : (c1 > nx ? nx : c1);
        if (!(c1 > c0))
            continue;
        int sign = x1[e] > x0[e] ? 1 : -1;
        for (Py_ssize_t col = (Py_ssize_t)c0; col < (Py_ssize_t)c1; col++) {
            double xc = ((double)col + 0.5) * h;
            double t = (xc - x0[e]) / (x1[e] - x0[e]);
            double yx = y0[e] + t * (y1[e] - y0[e]);
            /* rows whose centre yc = (j + 0.5) h lies at or above the crossing */
            double r = ceil(yx / h - 0.5);
            Py_ssize_t row = r < 0 ? 0 : (r > ny ? ny : (Py_ssize_t)r);
            acc[row * nx + col] += sign;
            /* a node centre within rounding of the edge may go either way: flag it */
            if (amb) {
                double q = yx / h - 0.5;
                if (r - q < 1e-7 && r >= 0 && r < ny)
                    amb[(Py_ssize_t)r * nx + col] = 1;
                if (r - q > 1.0 - 1e-7 && r >= 1 && r <= ny)
                    amb[((Py_ssize_t)r - 1) * nx + col] = 1;
            }
        }
    }
    for (Py_ssize_t iy = 0; iy < ny; iy++) {
        int32_t *orow = out + iy * nx;
        const int32_t *arow = acc + iy * nx;
        const int32_t *prev = iy ? orow - nx : NULL;
        for (Py_ssize_t ix = 0; ix < nx; ix++)
            orow[ix] = arow[ix] + (prev ? prev[ix] : 0);
    }
    Py_END_ALLOW_THREADS
    free(acc);
    release(&v);
    Py_RETURN_NONE;
}

static const char vector_bytes_doc[] =
    "vector_bytes(limit=0) -> int\n\n"
    "Return the vector width in bytes the backup uses (16, 32 AVX2 or 64 AVX-512F).\n"
    "A limit of 16, 32 or 64 caps it (for benchmarks); the CPU's own limit always holds.";

static PyObject *py_vector_bytes(PyObject *self, PyObject *args)
{
    Py_ssize_t limit = 0;
    if (!PyArg_ParseTuple(args, "|n", &limit))
        return NULL;
    int best = vector_level();
    if (limit) {
        int cap = limit >= 64 ? 2 : (limit >= 32 ? 1 : 0);
        level = cap < best ? cap : best;
    }
    return PyLong_FromLong(16L << level);
}

static PyMethodDef methods[] = {
    {"vector_bytes", py_vector_bytes, METH_VARARGS, vector_bytes_doc},
    {"backup", py_backup, METH_VARARGS, backup_doc},
    {"evaluate", py_evaluate, METH_VARARGS, evaluate_doc},
    {"stage_cost", py_stage_cost, METH_VARARGS, stage_cost_doc},
    {"winding", py_winding, METH_VARARGS, winding_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ckernel",
    "Compiled kernels of the offline DP (see tracker_planner.offline.kernel).", -1, methods,
};

PyMODINIT_FUNC PyInit__ckernel(void)
{
    level = vector_level();
    return PyModule_Create(&module);
}
