/* CPU kernel of the egocentric crops of robots on lattice poses (mapping/crops.py, _aligned_crops): per robot
 * and scale, the s x s block means of the map region around the robot (outside the map reads as 0), turned so
 * the robot faces up, written straight into the crops tensor.
 *
 * It computes what the torch path computes, in the same float32 order: F.avg_pool2d sums each block row by
 * row from 0 and divides by s * s, and cells outside the map add the zeros F.pad would have added. So both
 * paths give identical crops; tests/mapping/test_crops.py holds them to that. Built with the other kernels by
 * native.py.
 */
#include <stdint.h>

#include "kernel_layout.h"

typedef struct {
    int64_t size_rows, size_cols;    /* map [B, R, Cols] */
    int64_t crop_cells, num_scales;  /* crops [B, n_scales, C, C] */
    const float *maps;
    const int64_t *rows, *cols;      /* [B]: the robot's map cell */
    const int64_t *turns;            /* [B]: k = (2 - quarter turns) % 4 of rot90 */
    const int64_t *scales;           /* [n_scales] */
    float *crops;
} Crops;

const KernelField *kernel_layout_Crops(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(Crops),
        KERNEL_FIELD(Crops, size_rows),
        KERNEL_FIELD(Crops, size_cols),
        KERNEL_FIELD(Crops, crop_cells),
        KERNEL_FIELD(Crops, num_scales),
        KERNEL_FIELD(Crops, maps),
        KERNEL_FIELD(Crops, rows),
        KERNEL_FIELD(Crops, cols),
        KERNEL_FIELD(Crops, turns),
        KERNEL_FIELD(Crops, scales),
        KERNEL_FIELD(Crops, crops),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

static int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

/* Robots [begin, end). Block (q, p) (q along map rows, p along map columns) goes to crop cell (p, q) turned k
 * times by rot90, which takes (r, c) to (C - 1 - c, r): (p, q), (C-1-q, p), (C-1-p, C-1-q), (q, C-1-p).
 * The blocks of one block row accumulate together, cell by cell in each block's row-major order (so the loop
 * over blocks vectorises); cells outside the map are skipped, which is adding +0 to a sum that starts at +0. */
void aligned_crops(const Crops *c, int64_t begin, int64_t end) {
    const int64_t n = c->crop_cells, last = n - 1;
    float sums[n];
    for (int64_t b = begin; b < end; ++b) {
        const float *map = c->maps + b * c->size_rows * c->size_cols;
        for (int64_t si = 0; si < c->num_scales; ++si) {
            const int64_t scale = c->scales[si], half = (n * scale - 1) / 2;
            const int64_t top = c->rows[b] - half, left = c->cols[b] - half, k = c->turns[b];
            const float area = (float)(scale * scale);
            float *crop = c->crops + (b * c->num_scales + si) * n * n;
            for (int64_t q = 0; q < n; ++q) {
                for (int64_t p = 0; p < n; ++p) sums[p] = 0.0f;
                for (int64_t r = 0; r < scale; ++r) {
                    const int64_t row = top + q * scale + r;
                    if (row < 0 || row >= c->size_rows) continue;
                    const float *map_row = map + row * c->size_cols;
                    for (int64_t j = 0; j < scale; ++j) {
                        /* blocks p whose column left + p * s + j lies in the map */
                        int64_t p_lo = -floor_div(left + j, scale), p_hi = floor_div(c->size_cols - 1 - left - j, scale) + 1;
                        p_lo = p_lo < 0 ? 0 : p_lo;
                        p_hi = p_hi > n ? n : p_hi;
                        const float *cells = map_row + left + j;
#pragma omp simd
                        for (int64_t p = p_lo; p < p_hi; ++p) sums[p] += cells[p * scale];
                    }
                }
                for (int64_t p = 0; p < n; ++p) {
                    const int64_t r = k == 0 ? p : k == 1 ? last - q : k == 2 ? last - p : q;
                    const int64_t col = k == 0 ? q : k == 1 ? p : k == 2 ? last - q : last - p;
                    crop[r * n + col] = scale > 1 ? sums[p] / area : sums[p];
                }
            }
        }
    }
}

/* Gradient of the lattice crops wrt the window they were cut from (mapping/crops.py, _CropGradient): each
 * window cell lies in at most one block per scale, so its gradient is the sum over scales of that crop cell's
 * gradient divided by s * s (divided first, then summed over scales in order, as the torch path does). */
typedef struct {
    int64_t window_cells, crop_cells, num_scales; /* window [B, K, K], crops [B, n_scales, C, C] */
    const int64_t *rows, *cols;                   /* [B]: the robot's window cell */
    const int64_t *turns, *scales;                /* as in Crops */
    const float *grad_crops;
    float *grad_window;
} CropsGrad;

const KernelField *kernel_layout_CropsGrad(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(CropsGrad),
        KERNEL_FIELD(CropsGrad, window_cells),
        KERNEL_FIELD(CropsGrad, crop_cells),
        KERNEL_FIELD(CropsGrad, num_scales),
        KERNEL_FIELD(CropsGrad, rows),
        KERNEL_FIELD(CropsGrad, cols),
        KERNEL_FIELD(CropsGrad, turns),
        KERNEL_FIELD(CropsGrad, scales),
        KERNEL_FIELD(CropsGrad, grad_crops),
        KERNEL_FIELD(CropsGrad, grad_window),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

/* Block (q, p) lands in crop cell r * C + c = row_part(q) + col_part(p) (the turns of aligned_crops); per
 * window row and column these parts are looked up once, so the cells cost a gather each, no division. */
void crops_backward(const CropsGrad *c, int64_t begin, int64_t end) {
    const int64_t n = c->crop_cells, last = n - 1, cells = c->window_cells;
    int64_t row_part[cells], col_part[cells];
    for (int64_t b = begin; b < end; ++b) {
        float *window = c->grad_window + b * cells * cells;
        const int64_t k = c->turns[b];
        for (int64_t i = 0; i < cells * cells; ++i) window[i] = 0.0f;
        for (int64_t si = 0; si < c->num_scales; ++si) {
            const int64_t scale = c->scales[si], half = (n * scale - 1) / 2;
            const float area = (float)(scale * scale);
            const float *grad = c->grad_crops + (b * c->num_scales + si) * n * n;
            /* -1: the window row or column lies in no block of this scale's crop */
            for (int64_t i = 0; i < cells; ++i) {
                const int64_t q = floor_div(i - (c->rows[b] - half), scale);
                const int64_t p = floor_div(i - (c->cols[b] - half), scale);
                row_part[i] = q < 0 || q >= n ? -1 : k == 0 ? q : k == 1 ? (last - q) * n : k == 2 ? last - q : q * n;
                col_part[i] = p < 0 || p >= n ? -1 : k == 0 ? p * n : k == 1 ? p : k == 2 ? (last - p) * n : last - p;
            }
            for (int64_t i = 0; i < cells; ++i) {
                if (row_part[i] < 0) continue;
                const float *grad_row = grad + row_part[i];
                float *window_row = window + i * cells;
                for (int64_t j = 0; j < cells; ++j)
                    if (col_part[j] >= 0) window_row[j] += grad_row[col_part[j]] / area;
            }
        }
    }
}
