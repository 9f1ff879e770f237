/* Shortest paths over the frontier planner's 4-connected lattice (baselines/frontier.py _shortest_paths).
 *
 * The same relaxation as the numpy path, pass for pass: each sweep relaxes every line in the order +row, -row,
 * +col, -col, a node taking a move's candidate only where it is strictly better (by more than 1e-9), until a
 * sweep changes nothing. Forbidden moves cost BIG (1e6) as there, and costs at or past BIG become infinite at
 * the end. Every cost is a small integer, so sums are exact and both paths give the same costs and moves. */
#include <math.h>
#include <stdint.h>

#define BIG 1e6

static int relax(double *cost, int8_t *came_from, const double *edge, int64_t lines, int64_t length,
                 int64_t line_stride, int64_t step, int64_t edge_line_stride, int64_t edge_step, int8_t code) {
    /* Along each line, node j is reached from node j - 1 by the edge between them. */
    int changed = 0;
    for (int64_t line = 0; line < lines; ++line) {
        double *d = cost + line * line_stride;
        int8_t *cf = came_from + line * line_stride;
        const double *e = edge + line * edge_line_stride;
        for (int64_t j = 1; j < length; ++j) {
            double c = e[(j - 1) * edge_step];
            if (!isfinite(c)) c = BIG;
            double candidate = d[(j - 1) * step] + c;
            if (candidate < d[j * step] - 1e-9) {
                d[j * step] = candidate;
                cf[j * step] = code;
                changed = 1;
            }
        }
    }
    return changed;
}

/* cost [rows, cols] (inf but the start), came_from [rows, cols] (-1); down/up [rows - 1, cols]: the moves between
 * rows r and r + 1 (down: r -> r + 1, up: r + 1 -> r); right/left [rows, cols - 1] likewise between columns. */
void frontier_shortest_paths(int64_t rows, int64_t cols, const double *down, const double *up, const double *right,
                             const double *left, double *cost, int8_t *came_from) {
    int changed = 1;
    while (changed) {
        changed = 0;
        /* +row: lines are columns, walking rows upwards; edge (r -> r + 1) at down[r, c]. */
        changed |= relax(cost, came_from, down, cols, rows, 1, cols, 1, cols, 0);
        /* -row: walking rows downwards from the last; edge (r + 1 -> r) at up[r, c]. */
        changed |= relax(cost + (rows - 1) * cols, came_from + (rows - 1) * cols, up + (rows - 2) * cols, cols, rows,
                         1, -cols, 1, -cols, 1);
        /* +col: lines are rows; edge (c -> c + 1) at right[r, c]. */
        changed |= relax(cost, came_from, right, rows, cols, cols, 1, cols - 1, 1, 2);
        /* -col: walking columns from the last; edge (c + 1 -> c) at left[r, c]. */
        changed |= relax(cost + (cols - 1), came_from + (cols - 1), left + (cols - 2), rows, cols, cols, -1, cols - 1,
                         -1, 3);
    }
    for (int64_t i = 0; i < rows * cols; ++i)
        if (cost[i] >= BIG) cost[i] = INFINITY;
}
