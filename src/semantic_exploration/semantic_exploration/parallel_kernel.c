/* Runs the library's kernels on the OpenMP threads torch computes with (native.py links this library to the
 * libgomp torch has loaded, so both share one pool of threads). Kernel threads of their own would have to wait
 * for torch's workers, which spin for milliseconds after each torch op before they sleep: on a 2-core machine
 * the second kernel thread then started 2-3 ms late, a third of a 128x128 batch-64 render. Only
 * `#pragma omp parallel` is used (GOMP_parallel, in every libgomp since GCC 4.9), with work shared out by an
 * atomic counter.
 */
#include <stdint.h>

typedef void (*range_kernel)(const void *call, int64_t begin, int64_t end);

/* kernel(call, begin, end) over `chunks` consecutive ranges of the items 0 .. total - 1, on up to `threads`
 * threads, each taking the next range until none is left. */
void run_ranges(range_kernel kernel, const void *call, int64_t total, int64_t chunks, int32_t threads) {
    if (total <= 0) return;
    chunks = chunks < 1 ? 1 : (chunks > total ? total : chunks);
    threads = threads < 1 ? 1 : (threads > chunks ? (int32_t)chunks : threads);
    const int64_t size = (total + chunks - 1) / chunks;
    int64_t next = 0;
#pragma omp parallel num_threads(threads)
    for (int64_t lo = __atomic_fetch_add(&next, 1, __ATOMIC_RELAXED) * size; lo < total;
         lo = __atomic_fetch_add(&next, 1, __ATOMIC_RELAXED) * size)
        kernel(call, lo, lo + size < total ? lo + size : total);
}
