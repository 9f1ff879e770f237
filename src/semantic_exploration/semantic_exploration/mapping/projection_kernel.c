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
