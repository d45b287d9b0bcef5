/* The CPU's FMA peak, the yardstick for the direct kernels' GFLOP/s
 * (docs/performance.md): 12 independent chains of 8-lane fused multiply-adds, all in
 * registers, one per thread.
 *
 *   gcc -O3 -march=native -fopenmp examples/fma_peak.c -o /tmp/fma_peak && /tmp/fma_peak
 *   OMP_NUM_THREADS=1 /tmp/fma_peak
 */
#include <immintrin.h>
#include <omp.h>
#include <stdio.h>

int main(void) {
    const long n = 200000000;
    float sink = 0;
    double t0 = omp_get_wtime();
#pragma omp parallel reduction(+ : sink)
    {
        __m256 a[12];
        for (int i = 0; i < 12; i++) a[i] = _mm256_set1_ps(i * 0.001f);
        const __m256 x = _mm256_set1_ps(0.9999f), y = _mm256_set1_ps(0.00001f);
        for (long k = 0; k < n; k++)
            for (int i = 0; i < 12; i++) a[i] = _mm256_fmadd_ps(a[i], x, y);
        for (int i = 1; i < 12; i++) a[0] = _mm256_add_ps(a[0], a[i]);
        float out[8];
        _mm256_storeu_ps(out, a[0]);
        sink += out[0];
    }
    double t = omp_get_wtime() - t0;
    int threads = omp_get_max_threads();
    printf("%d threads: %.1f GFLOP/s (checksum %f)\n", threads, threads * n * 12.0 * 16 / t / 1e9, sink);
    return 0;
}
