/* acgpr roofline micro-benchmark: the memory bandwidth and the FP32 arithmetic peak of this
 * machine, measured with the compiler and flags of the FDTD kernel (pipelines/physics/roofline.py
 * turns the timings into GB/s and GFLOP/s; docs/roofline.md).
 *
 * acgpr_roof_stream: every thread of an OpenMP team of `threads` owns two float arrays of n
 * elements (one block, allocated and first touched by that thread) and runs `reps` passes of
 * a[i] = a[i] * s + b[i] over them: two loads and one store per element, the kernel's pattern of
 * read-modify-write fields and read-only coefficients (a store to a line just loaded, so no
 * write-allocate read beyond the bytes counted; a mul and an add, not contracted to an FMA under
 * -std=c99, as in the kernel), `repeats` times after one untimed pass. seconds[t] receives the
 * wall time of the t-th block of passes, from a barrier before its first pass to a barrier after
 * its last. Returns the number of threads whose allocation failed (0: success).
 *
 * acgpr_roof_peak: every thread runs `iters` rounds of independent 8-wide chains: with fma != 0,
 * NFMA chains of acc = acc * m + a (one FMA, 2 flops per lane); with fma == 0, NMUL chains of
 * acc = acc * m and NADD chains of acc = acc + a (the kernel's instruction mix: separate mul and
 * add). Enough chains to cover the latency of two pipes. Returns the seconds of the timed loop;
 * `sink` receives a sum of the accumulators so that nothing is optimised away.
 */
#define _POSIX_C_SOURCE 200112L /* posix_memalign under -std=c99 */
#include <stdlib.h>
#include <omp.h>
#ifdef __AVX__
#include <immintrin.h>
#endif

#define NFMA 10
#define NMUL 7
#define NADD 7
#define SKEW 336

static void stream_pass(float *restrict a, const float *restrict b, float s, long n) {
    for (long i = 0; i < n; i++) a[i] = a[i] * s + b[i];
    __asm__ __volatile__("" ::: "memory"); /* each pass is a pass: no fusion across passes */
}

static float *aligned_floats(long n) {
    void *p = NULL;
    return posix_memalign(&p, 64, (size_t)n * sizeof(float)) == 0 ? (float *)p : NULL;
}

int acgpr_roof_stream(long n, int reps, int repeats, int threads, float s, double *seconds) {
    double t0 = 0.0;
    int failures = 0;
    const int team = threads > 0 ? threads : omp_get_max_threads();
#pragma omp parallel num_threads(team) reduction(+ : failures)
    {
        /* one block per thread, the arrays staggered by SKEW floats so that a store to a and
         * the next loads of b do not alias modulo 4 KiB */
        float *a = aligned_floats(2 * n + SKEW);
        const int ok = a != NULL;
        float *b = ok ? a + n + SKEW : NULL;
        if (ok) {
            for (long i = 0; i < n; i++) { a[i] = 0.0f; b[i] = 1.0f; }
            stream_pass(a, b, s, n);
        } else {
            failures += 1;
        }
        for (int t = 0; t < repeats; t++) {
#pragma omp barrier
#pragma omp master
            t0 = omp_get_wtime();
#pragma omp barrier
            if (ok)
                for (int r = 0; r < reps; r++) stream_pass(a, b, s, n);
#pragma omp barrier
#pragma omp master
            seconds[t] = omp_get_wtime() - t0;
        }
        free(a);
    }
    return failures;
}

#ifdef __AVX__
static float peak_fma(long iters, float m, float a) {
    __m256 acc[NFMA];
    const __m256 vm = _mm256_set1_ps(m), va = _mm256_set1_ps(a);
    for (int k = 0; k < NFMA; k++) acc[k] = _mm256_set1_ps(1.0f + 0.001f * k);
    for (long it = 0; it < iters; it++)
        for (int k = 0; k < NFMA; k++)
#ifdef __FMA__
            acc[k] = _mm256_fmadd_ps(acc[k], vm, va);
#else
            acc[k] = _mm256_add_ps(_mm256_mul_ps(acc[k], vm), va);
#endif
    __m256 s = acc[0];
    for (int k = 1; k < NFMA; k++) s = _mm256_add_ps(s, acc[k]);
    float out[8];
    _mm256_storeu_ps(out, s);
    return out[0] + out[7];
}

static float peak_muladd(long iters, float m, float a) {
    __m256 mu[NMUL], ad[NADD];
    const __m256 vm = _mm256_set1_ps(m), va = _mm256_set1_ps(a);
    for (int k = 0; k < NMUL; k++) mu[k] = _mm256_set1_ps(1.0f + 0.001f * k);
    for (int k = 0; k < NADD; k++) ad[k] = _mm256_set1_ps(2.0f + 0.001f * k);
    for (long it = 0; it < iters; it++) {
        for (int k = 0; k < NMUL; k++) mu[k] = _mm256_mul_ps(mu[k], vm);
        for (int k = 0; k < NADD; k++) ad[k] = _mm256_add_ps(ad[k], va);
    }
    __m256 s = _mm256_add_ps(mu[0], ad[0]);
    for (int k = 1; k < NMUL; k++) s = _mm256_add_ps(s, mu[k]);
    for (int k = 1; k < NADD; k++) s = _mm256_add_ps(s, ad[k]);
    float out[8];
    _mm256_storeu_ps(out, s);
    return out[0] + out[7];
}
#endif

/* Flops per round of one thread's loop (all lanes), for the Python side. */
int acgpr_roof_peak_flops_per_iter(int fma) {
#ifdef __AVX__
    return fma ? NFMA * 8 * 2 : (NMUL + NADD) * 8;
#else
    (void)fma;
    return 0;
#endif
}

double acgpr_roof_peak(long iters, int threads, int fma, float m, float a, float *sink) {
    double t0 = 0.0, t1 = 0.0;
    float total = 0.0f;
    const int team = threads > 0 ? threads : omp_get_max_threads();
#pragma omp parallel num_threads(team) reduction(+ : total)
    {
#pragma omp barrier
#pragma omp master
        t0 = omp_get_wtime();
#pragma omp barrier
#ifdef __AVX__
        total += fma ? peak_fma(iters, m, a) : peak_muladd(iters, m, a);
#else
        total += m + a;
#endif
#pragma omp barrier
#pragma omp master
        t1 = omp_get_wtime();
    }
    *sink = total;
    return t1 - t0;
}
