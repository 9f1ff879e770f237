/* Fused CPU kernel of the level-camera renderer (sim/render.py). It takes a tile of TILE neighbouring image
 * columns at a time: marches their rays together through the grid, one crossing of every ray per step in SIMD
 * lanes, then shades the tile row by row (lanes = columns) in two passes, with no per-crossing or per-pixel
 * temporaries beyond the tile's.
 *
 * It computes exactly what Renderer._march and Renderer._shade compute with torch ops, in the same float32
 * operations and order (torch's addcmul is one fused multiply-add on CPUs with FMA, hence ADDCMUL), so both
 * paths give identical images; tests/sim/test_render_native.py holds them to that. Functions name the torch
 * methods they mirror. Built by native.py with the system C compiler and called through ctypes (which drops
 * the GIL); parallel_kernel.c's run_ranges shares the tiles out to the threads one at a time.
 */
#include <math.h>
#include <stdint.h>

#include "kernel_layout.h"
#include <string.h>

typedef struct {
    /* camera and grid */
    int32_t width, height, rows, cols, texture_bits, mip_levels;
    float fx, cy, mount_height, max_depth, inv_cell, key_scale, key_unit, texel_scale, face_footprint, depth_falloff;
    double window, max_depth_loop; /* the torch path steps its windows in Python floats (double) */
    int64_t key_depth_mask, key_depth_shift;
    /* per packed cell */
    const float *cell_height, *cell_plane, *cell_light;
    /* per hit id (cell << 1 | x-face) and per pixel state */
    const int32_t *hid_state;
    const float *band_lo, *band_hi, *state_brightness;
    const uint8_t *state_label, *state_material, *state_surface;
    const int32_t *state_mip, *mip_offsets, *atlas;
    /* per image row (+1 overflow row for sentinels) */
    const float *inv_row_slope, *neg_row_slope, *top_footprint;
    const int64_t *sentinel_row;
} Scene;

const KernelField *kernel_layout_Scene(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(Scene),
        KERNEL_FIELD(Scene, width),
        KERNEL_FIELD(Scene, height),
        KERNEL_FIELD(Scene, rows),
        KERNEL_FIELD(Scene, cols),
        KERNEL_FIELD(Scene, texture_bits),
        KERNEL_FIELD(Scene, mip_levels),
        KERNEL_FIELD(Scene, fx),
        KERNEL_FIELD(Scene, cy),
        KERNEL_FIELD(Scene, mount_height),
        KERNEL_FIELD(Scene, max_depth),
        KERNEL_FIELD(Scene, inv_cell),
        KERNEL_FIELD(Scene, key_scale),
        KERNEL_FIELD(Scene, key_unit),
        KERNEL_FIELD(Scene, texel_scale),
        KERNEL_FIELD(Scene, face_footprint),
        KERNEL_FIELD(Scene, depth_falloff),
        KERNEL_FIELD(Scene, window),
        KERNEL_FIELD(Scene, max_depth_loop),
        KERNEL_FIELD(Scene, key_depth_mask),
        KERNEL_FIELD(Scene, key_depth_shift),
        KERNEL_FIELD(Scene, cell_height),
        KERNEL_FIELD(Scene, cell_plane),
        KERNEL_FIELD(Scene, cell_light),
        KERNEL_FIELD(Scene, hid_state),
        KERNEL_FIELD(Scene, band_lo),
        KERNEL_FIELD(Scene, band_hi),
        KERNEL_FIELD(Scene, state_brightness),
        KERNEL_FIELD(Scene, state_label),
        KERNEL_FIELD(Scene, state_material),
        KERNEL_FIELD(Scene, state_surface),
        KERNEL_FIELD(Scene, state_mip),
        KERNEL_FIELD(Scene, mip_offsets),
        KERNEL_FIELD(Scene, atlas),
        KERNEL_FIELD(Scene, inv_row_slope),
        KERNEL_FIELD(Scene, neg_row_slope),
        KERNEL_FIELD(Scene, top_footprint),
        KERNEL_FIELD(Scene, sentinel_row),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

typedef struct {
    int64_t rays;                /* batch * width */
    const float *family_x;       /* [rays, 9]: the torch path's x-family rows */
    const float *family_y;       /* [rays, 9] */
    const int64_t *ray_base;     /* [rays]: offset of the ray's building in the packed cells */
    const int64_t *ray_sentinel; /* [rays]: the building's sentinel key */
    const float *px, *py, *dir_x, *dir_y; /* [rays] */
    const float *exposure;       /* [batch] */
    const float *noise;          /* bank, or NULL for noise-free images */
    const int64_t *noise_start;  /* [batch]: start of each frame's window in the bank */
    uint8_t *rgb;                /* [batch, H, W, 3] */
    uint8_t *labels, *material, *surface; /* [batch, H, W]; material and surface may be NULL (not wanted) */
    float *depth;                /* [batch, H, W] */
} Batch;

const KernelField *kernel_layout_Batch(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(Batch),
        KERNEL_FIELD(Batch, rays),
        KERNEL_FIELD(Batch, family_x),
        KERNEL_FIELD(Batch, family_y),
        KERNEL_FIELD(Batch, ray_base),
        KERNEL_FIELD(Batch, ray_sentinel),
        KERNEL_FIELD(Batch, px),
        KERNEL_FIELD(Batch, py),
        KERNEL_FIELD(Batch, dir_x),
        KERNEL_FIELD(Batch, dir_y),
        KERNEL_FIELD(Batch, exposure),
        KERNEL_FIELD(Batch, noise),
        KERNEL_FIELD(Batch, noise_start),
        KERNEL_FIELD(Batch, rgb),
        KERNEL_FIELD(Batch, labels),
        KERNEL_FIELD(Batch, material),
        KERNEL_FIELD(Batch, surface),
        KERNEL_FIELD(Batch, depth),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

#define TILE 16 /* image columns marched, then shaded row by row, together */

static inline float clampf(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Per lane (ray) of a tile: its grid-line family's marching constants (the torch path's family columns), its
 * first crossing of this window, the building's ceiling, crossings left in this window and building offset. */
typedef struct {
    const float *first, *step, *own_cell, *own_sign, *across_pos, *across_dir, *across_first, *across_step;
    const float *begin, *ceiling;
    const int32_t *todo, *base;
} Lanes;

/* Where one crossing of every ray of a tile lies (the first half of Renderer._events): per lane the entered
 * cell, its entry depth and exit depth. */
typedef struct {
    float entry[TILE], exit_[TILE];
    int32_t cell[TILE];
} Crossings;

#define LOOKAHEAD 16 /* crossings of a tile located (and their cells prefetched) before their heights are read */

/* Locates crossing k of every ray of a tile. Kept out of line (like `crossing_level`): inlined into march,
 * GCC no longer vectorizes it. */
__attribute__((noinline)) static void crossing_cells(const Scene *restrict s, const Lanes *restrict l, int axis,
                                                     int k, Crossings *restrict out) {
    const float max_row = (float)(s->rows - 1), max_col = (float)(s->cols - 1), cols = (float)s->cols;
    const float inv_cell = s->inv_cell;
#pragma omp simd
    for (int t = 0; t < TILE; ++t) {
        const float index = l->begin[t] + (float)k;
        const float step = l->step[t], across_first = l->across_first[t], across_step = l->across_step[t];
        const float raw = l->first[t] + index * step;
        const float entry = raw < 0.0f ? 0.0f : raw;
        /* Exit: the next crossing of either family; the cell is read at the middle of the segment. */
        const float across_next = across_first + (floorf((entry - across_first) / across_step) + 1.0f) * across_step;
        const float exit_ = raw + step < across_next ? raw + step : across_next;
        const float across_cell = floorf((l->across_pos[t] + 0.5f * (entry + exit_) * l->across_dir[t]) * inv_cell);
        const float own = l->own_cell[t] + l->own_sign[t] * (index + 1.0f);
        const float row = clampf(axis == 0 ? across_cell : own, 0.0f, max_row);
        const float col = clampf(axis == 0 ? own : across_cell, 0.0f, max_col);
        out->entry[t] = entry;
        out->exit_[t] = exit_;
        out->cell[t] = l->base[t] + (int32_t)(row * cols + col);
    }
}

/* The rest of Renderer._events for crossing k (located in `c`) of every ray of a tile: per lane the entered
 * cell's hit id, entry depth in key units and covered row (the overflow row where the lane has no crossing
 * left); accumulates the lanes' full-height flags and highest visible rows. */
__attribute__((noinline)) static void crossing_level(const Scene *restrict s, const Lanes *restrict l, int axis, int k,
                                                     const Crossings *restrict c, int32_t *restrict units,
                                                     int32_t *restrict hid, int32_t *restrict level,
                                                     int32_t *restrict full, float *restrict top_row_min) {
    const float height = (float)s->height, mount_height = s->mount_height, cy = s->cy;
    const float fx = s->fx, key_scale = s->key_scale;
    const float *restrict cell_height = s->cell_height;
    const int32_t overflow_row = s->height;
#pragma omp simd
    for (int t = 0; t < TILE; ++t) {
        const int valid = k < l->todo[t];
        const float entry = c->entry[t], exit_ = c->exit_[t];
        const int32_t cell = c->cell[t];
        const float top = cell_height[cell];
        /* Cells at least as tall as the camera show their near top edge, lower ones their far top edge. */
        const float above_camera = top - mount_height;
        float edge_depth = above_camera >= 0.0f ? entry : exit_;
        edge_depth = edge_depth < 1e-6f ? 1e-6f : edge_depth;
        const float top_row = cy - fx * above_camera / edge_depth;
        units[t] = (int32_t)nearbyintf(entry * key_scale);
        hid[t] = cell * 2 + (1 - axis);
        const int32_t row_level = (int32_t)clampf(ceilf(top_row), 0.0f, height);
        level[t] = valid ? row_level : overflow_row;
        full[t] |= valid & (top >= l->ceiling[t]);
        top_row_min[t] = valid & (top_row < top_row_min[t]) ? top_row : top_row_min[t];
    }
}

/* Renderer._march for the `count` (at most TILE) rays from `first`: the smallest hit key per image row of each,
 * in best[v * TILE + t] (row H overflows), row by row so that the shading reads it in place. The rays advance
 * together, one crossing of each per step, so the arithmetic of a step runs in SIMD lanes (one lane per ray). */
static void march(const Scene *s, const Batch *b, int64_t first, int count, int64_t *restrict best) {
    const int stride = s->height + 1;
    float family[2][8][TILE], ceiling[TILE], counter[2][TILE], top_row_min[TILE];
    int32_t base[TILE], done[TILE];
    for (int t = 0; t < TILE; ++t) {
        /* Lanes past `count` repeat the first ray (safe cell indices) and start done: with no crossing left,
         * their steps only ever touch their overflow row, which nothing reads. */
        const int64_t ray = first + (t < count ? t : 0);
        for (int axis = 0; axis < 2; ++axis) {
            const float *f = (axis == 0 ? b->family_x : b->family_y) + ray * 9;
            for (int i = 0; i < 8; ++i) family[axis][i][t] = f[i];
        }
        ceiling[t] = b->family_x[ray * 9 + 8];
        base[t] = (int32_t)b->ray_base[ray];
        counter[0][t] = -1.0f; /* the x family's crossing -1 is the start cell, entered at depth 0 */
        counter[1][t] = 0.0f;
        top_row_min[t] = INFINITY;
        done[t] = t >= count;
        for (int v = 0; v < stride; ++v) best[v * TILE + t] = b->ray_sentinel[ray] + s->sentinel_row[v];
    }
    for (double start = 0.0; start < s->max_depth_loop;) {
        const double end = fmin(start + s->window, s->max_depth_loop);
        const float end_f = (float)end;
        int32_t full[TILE] = {0};
        for (int axis = 0; axis < 2; ++axis) {
            const float *first_ = family[axis][0], *step_ = family[axis][1], *own_cell_ = family[axis][2],
                        *own_sign_ = family[axis][3], *across_pos_ = family[axis][4], *across_dir_ = family[axis][5],
                        *across_first_ = family[axis][6], *across_step_ = family[axis][7];
            float *begin_ = counter[axis];
            /* _crossings_until: crossings begin .. stop - 1 lie in this window */
            float stop_[TILE];
            int32_t todo[TILE];
            int steps = 0;
            const Lanes lanes = {first_, step_, own_cell_, own_sign_, across_pos_, across_dir_, across_first_,
                                 across_step_, begin_, ceiling, todo, base};
            for (int t = 0; t < TILE; ++t) {
                float stop = ceilf((end_f - first_[t]) / step_[t]);
                stop_[t] = stop < 0.0f ? 0.0f : stop;
                todo[t] = done[t] || stop_[t] <= begin_[t] ? 0 : (int32_t)(stop_[t] - begin_[t]);
                if (todo[t] > steps) steps = todo[t];
            }
            /* The crossings are located LOOKAHEAD at a time and their cells' heights prefetched, so that the
             * height reads (the grids are far larger than the caches) overlap instead of stalling each step. */
            Crossings ahead[LOOKAHEAD];
            for (int k0 = 0; k0 < steps; k0 += LOOKAHEAD) {
                const int chunk = steps - k0 < LOOKAHEAD ? steps - k0 : LOOKAHEAD;
                for (int i = 0; i < chunk; ++i) {
                    crossing_cells(s, &lanes, axis, k0 + i, &ahead[i]);
                    for (int t = 0; t < TILE; ++t) __builtin_prefetch(s->cell_height + ahead[i].cell[t]);
                }
                for (int i = 0; i < chunk; ++i) {
                    int32_t units[TILE], hid[TILE], level[TILE];
                    crossing_level(s, &lanes, axis, k0 + i, &ahead[i], units, hid, level, full, top_row_min);
                    /* Each lane updates a slot of its own column: no two lanes collide, so this is a vector
                     * gather, min and scatter, with no branch to mispredict. */
#pragma omp simd
                    for (int t = 0; t < TILE; ++t) {
                        const int64_t key = ((int64_t)units[t] << s->key_depth_shift) | (uint32_t)hid[t];
                        int64_t *slot = best + level[t] * TILE + t;
                        *slot = key < *slot ? key : *slot;
                    }
                }
            }
            for (int t = 0; t < TILE; ++t)
                if (!done[t]) begin_[t] = stop_[t] > begin_[t] ? stop_[t] : begin_[t];
        }
        int all_done = 1;
        for (int t = 0; t < TILE; ++t) {
            done[t] |= full[t] || top_row_min[t] <= 0.0f;
            all_done &= done[t];
        }
        if (all_done) break;
        start = end;
    }
    /* A row is covered by the first cell whose visible top is at or above it: min over rows below. */
    for (int v = 1; v < s->height; ++v)
#pragma omp simd
        for (int t = 0; t < TILE; ++t) {
            const int64_t above = best[(v - 1) * TILE + t], own = best[v * TILE + t];
            best[v * TILE + t] = above < own ? above : own;
        }
}

/* torch's addcmul is one fused multiply-add where the CPU has FMA (its vector kernels are built for it). */
#ifdef __FMA__
#define ADDCMUL(self, a, b) fmaf((a), (b), (self))
#else
#define ADDCMUL(self, a, b) ((self) + (a) * (b))
#endif

/* Per lane (image column) of a tile, the column's ray: position and direction per metre of z-depth. */
typedef struct {
    float px[TILE], py[TILE], dir_x[TILE], dir_y[TILE];
} TileRays;

/* Renderer._shade up to the texture fetch, for row v of a tile: per lane the depth, pixel state, atlas texel and
 * brightness of the pixel whose hit key is keys[t]. Out of line so that GCC vectorizes it. */
__attribute__((noinline)) static void shade_row(const Scene *restrict s, const TileRays *restrict r, int v,
                                                float exposure, const int64_t *restrict keys,
                                                float *restrict depth_out, int32_t *restrict state_out,
                                                int32_t *restrict texel_out, float *restrict brightness_out) {
    const float inv_row_slope = s->inv_row_slope[v], neg_row_slope = s->neg_row_slope[v];
    const float top_footprint = s->top_footprint[v], face_footprint = s->face_footprint;
    const float key_unit = s->key_unit, max_depth = s->max_depth, mount_height = s->mount_height;
    const float texel_scale = s->texel_scale, depth_falloff = s->depth_falloff;
    const int32_t texture_mask = (1 << s->texture_bits) - 1, texture_bits = s->texture_bits;
    const int32_t depth_mask = (int32_t)s->key_depth_mask, max_level = 127 + s->mip_levels - 1;
#pragma omp simd
    for (int t = 0; t < TILE; ++t) {
        const int32_t hid = (int32_t)(keys[t] & 0xFFFFFFFF), units = (int32_t)(keys[t] >> 32);
        const float entry = (float)(units & depth_mask) * key_unit;
        const int32_t cell = hid >> 1;
        /* A pixel sees the cell's face where the ray reaches the cell's top plane after the entry depth. */
        const float plane_depth = s->cell_plane[cell] * inv_row_slope;
        const int32_t face = entry >= plane_depth;
        float depth = entry > plane_depth ? entry : plane_depth;
        depth = depth > max_depth ? max_depth : depth;
        const float hit_x = ADDCMUL(r->px[t], depth, r->dir_x[t]);
        const float hit_y = ADDCMUL(r->py[t], depth, r->dir_y[t]);
        const float hit_z = ADDCMUL(mount_height, depth, neg_row_slope);
        int32_t state = s->hid_state[hid];
        const int32_t in_band = face & (hit_z >= s->band_lo[state]) & (hit_z < s->band_hi[state]);
        state += (face << 1) + in_band;
        /* Texture coordinates: (x, y) on horizontal surfaces; (x + y, height) on vertical faces. */
        const float tex_u = ADDCMUL(hit_x, hit_y, (float)face);
        const float tex_v = face ? hit_z : hit_y;
        const int32_t texel_u = (int32_t)(tex_u * texel_scale) & texture_mask;
        const int32_t texel_v = (int32_t)(tex_v * texel_scale) & texture_mask;
        /* Mip level floor(log2(footprint)) from the float exponent bits. */
        const float footprint = depth * (face ? face_footprint : top_footprint);
        union {
            float f;
            int32_t i;
        } bits = {footprint};
        int32_t level = bits.i >> 23;
        level = (level < 127 ? 127 : (level > max_level ? max_level : level)) - 127;
        texel_out[t] = s->mip_offsets[s->state_mip[state] + level] + ((texel_v >> level) << texture_bits) +
                       (texel_u >> level);
        const float light = s->cell_light[cell] * s->state_brightness[state];
        brightness_out[t] = light * exposure / (depth * depth_falloff + 1.0f);
        depth_out[t] = depth;
        state_out[t] = state;
    }
}

/* The rest of Renderer._shade for one row of a tile: the noise-free colour [3][TILE] of texels `texel` lit by
 * `brightness`. */
__attribute__((noinline)) static void colour_row(const Scene *restrict s, const int32_t *restrict texel,
                                                 const float *restrict brightness, float *restrict colour) {
#pragma omp simd
    for (int t = 0; t < TILE; ++t) {
        const int32_t albedo = s->atlas[texel[t]];
        colour[t] = (float)(albedo & 0xFF) * brightness[t];
        colour[TILE + t] = (float)((albedo >> 8) & 0xFF) * brightness[t];
        colour[2 * TILE + t] = (float)((albedo >> 16) & 0xFF) * brightness[t];
    }
}

/* _output's noise and clamp, and the images' writes, for one row of a full tile (TILE columns): fixed-length
 * loops that GCC vectorizes. `noise` is the row's [3 * TILE] noise, zeros for noise-free images: the colours
 * are >= 0, so adding +0 changes no bit. */
__attribute__((noinline)) static void store_row(const Scene *restrict s, const float *restrict colour,
                                                const float *restrict noise, const float *restrict depth,
                                                const int32_t *restrict state, uint8_t *restrict rgb,
                                                uint8_t *restrict labels, uint8_t *restrict material,
                                                uint8_t *restrict surface, float *restrict depth_out) {
#pragma omp simd
    for (int i = 0; i < 3 * TILE; ++i) /* pixel i / 3, channel i % 3 */
        rgb[i] = (uint8_t)clampf(colour[(i % 3) * TILE + i / 3] + noise[i], 0.0f, 255.0f);
#pragma omp simd
    for (int t = 0; t < TILE; ++t) {
        labels[t] = s->state_label[state[t]];
        depth_out[t] = depth[t];
    }
    if (!material) return;
#pragma omp simd
    for (int t = 0; t < TILE; ++t) {
        material[t] = s->state_material[state[t]];
        surface[t] = s->state_surface[state[t]];
    }
}

/* Renderer._shade and _output's noise and clamp for a tile of `count` columns from ray `first` (all of one
 * frame) whose pixels' hit keys are keys[v * TILE + t]. Two passes over the rows: the first finds every pixel's
 * texel and prefetches it, so the second's texture fetches (the atlas is far larger than the caches) overlap
 * instead of waiting one row at a time. Rows outermost, so the writes of the images stay contiguous. `work`
 * holds 4 * H * TILE words of scratch. */
static void shade(const Scene *s, const Batch *b, int64_t first, int count, const int64_t *keys, int32_t *work) {
    const int64_t frame = first / s->width, u0 = first % s->width;
    const int height = s->height;
    const float *noise = b->noise ? b->noise + b->noise_start[frame] : NULL;
    TileRays rays;
    for (int t = 0; t < TILE; ++t) {
        const int64_t ray = first + (t < count ? t : 0);
        rays.px[t] = b->px[ray], rays.py[t] = b->py[ray], rays.dir_x[t] = b->dir_x[ray], rays.dir_y[t] = b->dir_y[ray];
    }
    int32_t *state = work, *texel = work + height * TILE;
    float *depth = (float *)(work + 2 * height * TILE), *brightness = (float *)(work + 3 * height * TILE);
    for (int v = 0; v < height; ++v) {
        const int row = v * TILE;
        shade_row(s, &rays, v, b->exposure[frame], keys + row, depth + row, state + row, texel + row,
                  brightness + row);
        for (int t = 0; t < TILE; ++t) __builtin_prefetch(s->atlas + texel[row + t]);
    }
    float colour[3 * TILE];
    static const float no_noise[3 * TILE] = {0.0f};
    for (int v = 0; v < height; ++v) {
        const int row = v * TILE;
        colour_row(s, texel + row, brightness + row, colour);
        const int64_t row_pixel = (frame * height + v) * s->width + u0;
        const float *row_noise = noise ? noise + ((int64_t)v * s->width + u0) * 3 : NULL;
        if (count == TILE) {
            store_row(s, colour, row_noise ? row_noise : no_noise, depth + row, state + row, b->rgb + row_pixel * 3,
                      b->labels + row_pixel, b->material ? b->material + row_pixel : NULL,
                      b->material ? b->surface + row_pixel : NULL, b->depth + row_pixel);
            continue;
        }
        for (int t = 0; t < count; ++t) {
            const int64_t pixel = row_pixel + t;
            for (int ch = 0; ch < 3; ++ch) {
                float c = colour[ch * TILE + t];
                if (row_noise) c += row_noise[t * 3 + ch];
                b->rgb[pixel * 3 + ch] = (uint8_t)clampf(c, 0.0f, 255.0f);
            }
            b->labels[pixel] = s->state_label[state[row + t]];
            if (b->material) {
                b->material[pixel] = s->state_material[state[row + t]];
                b->surface[pixel] = s->state_surface[state[row + t]];
            }
            b->depth[pixel] = depth[row + t];
        }
    }
}

/* Image columns per tile: a frame is ceil(width / TILE) tiles (render.py asks, so the two never disagree). */
int32_t render_tile_columns(void) { return TILE; }

/* One render call: the scene and the batch. */
typedef struct {
    const Scene *scene;
    const Batch *batch;
} RenderCall;

const KernelField *kernel_layout_RenderCall(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(RenderCall),
        KERNEL_FIELD(RenderCall, scene),
        KERNEL_FIELD(RenderCall, batch),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

/* Renders tiles begin .. end - 1 of the batch (TILE columns of one frame each, frame by frame). Columns are
 * independent, so the images do not depend on which thread rendered which tile. */
void render_tiles(const RenderCall *call, int64_t begin, int64_t end) {
    const Scene *s = call->scene;
    const Batch *b = call->batch;
    int64_t keys[(s->height + 1) * TILE];
    int32_t work[4 * s->height * TILE];
    const int64_t tiles_per_frame = (s->width + TILE - 1) / TILE;
    for (int64_t tile = begin; tile < end; ++tile) {
        const int64_t frame = tile / tiles_per_frame, column = tile % tiles_per_frame * TILE;
        const int count = (int)(s->width - column < TILE ? s->width - column : TILE);
        march(s, b, frame * s->width + column, count, keys);
        shade(s, b, frame * s->width + column, count, keys, work);
    }
}
