/* Fused CPU kernel of the floor projection's geometry (mapping/projection.py, FloorProjector.project): for
 * every cell of every robot's window, the grid_sample coordinates of its centre in the image and whether
 * it is observed (in front of the camera, within range, inside the image).
 *
 * It computes exactly what the torch path computes, in the same float32 operations and order (each torch op
 * is one rounding; no FMA contraction), so both paths give identical grids and masks;
 * tests/mapping/test_projection.py holds them to that. Built with the renderer's kernel by native.py.
 */
#include <math.h>
#include <stdint.h>

#include "kernel_layout.h"

typedef struct {
    int64_t robots, cells;          /* batch, window side K */
    const float *homography;        /* [B, 3, 3]: window offset (dx, dy, 1) -> grid_sample units (homogeneous) */
    const float *row_offsets;       /* [B, K]: dy of each window row from the robot's cell (m) */
    const float *col_offsets;       /* [B, K]: dx of each window column */
    const float *to_centre_x;       /* [B]: robot's cell centre minus the robot's position (m) */
    const float *to_centre_y;       /* [B] */
    float min_depth, range_sq, rim_u, rim_v;
    float *grid;                    /* [B, K, K, 2] out: (u, v) */
    uint8_t *observed;              /* [B, K, K] out: bool */
} Projection;

const KernelField *kernel_layout_Projection(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(Projection),
        KERNEL_FIELD(Projection, robots),
        KERNEL_FIELD(Projection, cells),
        KERNEL_FIELD(Projection, homography),
        KERNEL_FIELD(Projection, row_offsets),
        KERNEL_FIELD(Projection, col_offsets),
        KERNEL_FIELD(Projection, to_centre_x),
        KERNEL_FIELD(Projection, to_centre_y),
        KERNEL_FIELD(Projection, min_depth),
        KERNEL_FIELD(Projection, range_sq),
        KERNEL_FIELD(Projection, rim_u),
        KERNEL_FIELD(Projection, rim_v),
        KERNEL_FIELD(Projection, grid),
        KERNEL_FIELD(Projection, observed),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

/* Robots [begin, end). */
void project_window(const Projection *p, int64_t begin, int64_t end) {
    const int64_t k = p->cells;
    for (int64_t b = begin; b < end; ++b) {
        const float *h = p->homography + b * 9;
        const float *rows = p->row_offsets + b * k, *cols = p->col_offsets + b * k;
        const float tcx = p->to_centre_x[b], tcy = p->to_centre_y[b];
        for (int64_t i = 0; i < k; ++i) {
            /* on_window: (coefficient[1] * row offset) + (coefficient[0] * column offset + coefficient[2]) */
            const float row_u = h[1] * rows[i], row_v = h[4] * rows[i], row_z = h[7] * rows[i];
            const float dy = tcy + rows[i];
            const float dy_sq = dy * dy;
            float *grid = p->grid + (b * k + i) * k * 2;
            uint8_t *observed = p->observed + (b * k + i) * k;
            for (int64_t j = 0; j < k; ++j) {
                float depth = row_z + (h[6] * cols[j] + h[8]);
                const int in_front = depth > p->min_depth;
                depth = in_front ? depth : 1.0f;
                const float u = (row_u + (h[0] * cols[j] + h[2])) / depth;
                const float v = (row_v + (h[3] * cols[j] + h[5])) / depth;
                const float dx = tcx + cols[j];
                const int in_range = dy_sq + dx * dx <= p->range_sq;
                const int in_image = fabsf(u) <= p->rim_u && fabsf(v) <= p->rim_v;
                grid[2 * j] = u;
                grid[2 * j + 1] = v;
                observed[j] = (uint8_t)(in_front && in_range && in_image);
            }
        }
    }
}

/* Backward of the sampling (grid_sample, bilinear, border padding, align_corners=True) for the observed cells
 * only: unobserved cells get a zero gradient (torch.where), which adds nothing. Each cell scatters its
 * gradient onto its four corner pixels in cell order, as torch's grid_sampler_2d_backward does, with its
 * float32 weights; images are disjoint per robot, so robots may run on separate threads. */
typedef struct {
    int64_t cells, height, width;   /* window side K; image H, W */
    const float *grid;              /* [B, K, K, 2] */
    const uint8_t *observed;        /* [B, K, K] */
    const float *grad_cells;        /* [B, K, K] */
    float *grad_image;              /* [B, H, W] out, zero on entry */
} SampleGrad;

const KernelField *kernel_layout_SampleGrad(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(SampleGrad),
        KERNEL_FIELD(SampleGrad, cells),
        KERNEL_FIELD(SampleGrad, height),
        KERNEL_FIELD(SampleGrad, width),
        KERNEL_FIELD(SampleGrad, grid),
        KERNEL_FIELD(SampleGrad, observed),
        KERNEL_FIELD(SampleGrad, grad_cells),
        KERNEL_FIELD(SampleGrad, grad_image),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

static float unnormalised_border(float coordinate, int64_t size) {
    const float pixel = ((coordinate + 1.0f) / 2.0f) * (float)(size - 1);
    return fminf((float)(size - 1), fmaxf(pixel, 0.0f));
}

void sample_backward(const SampleGrad *g, int64_t begin, int64_t end) {
    const int64_t cells = g->cells * g->cells, h = g->height, w = g->width;
    for (int64_t b = begin; b < end; ++b) {
        const float *grid = g->grid + b * cells * 2, *grad = g->grad_cells + b * cells;
        const uint8_t *observed = g->observed + b * cells;
        float *image = g->grad_image + b * h * w;
        for (int64_t i = 0; i < cells; ++i) {
            if (!observed[i]) continue;
            const float x = unnormalised_border(grid[2 * i], w), y = unnormalised_border(grid[2 * i + 1], h);
            const float x0 = floorf(x), y0 = floorf(y), x1 = x0 + 1.0f, y1 = y0 + 1.0f;
            const float gout = grad[i];
            const float nw = (x1 - x) * (y1 - y), ne = (x - x0) * (y1 - y);
            const float sw = (x1 - x) * (y - y0), se = (x - x0) * (y - y0);
            const int64_t c0 = (int64_t)x0, r0 = (int64_t)y0;
            const int right = c0 + 1 < w, below = r0 + 1 < h;
            image[r0 * w + c0] += nw * gout;
            if (right) image[r0 * w + c0 + 1] += ne * gout;
            if (below) image[(r0 + 1) * w + c0] += sw * gout;
            if (right && below) image[(r0 + 1) * w + c0 + 1] += se * gout;
        }
    }
}
