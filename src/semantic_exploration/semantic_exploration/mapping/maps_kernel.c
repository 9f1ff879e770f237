/* CPU kernel of the in-place map update's frame part (mapping/maps.py, update_maps(in_place=True)): per robot,
 * the projected window's confidence is added to the AEM on the observed cells inside the map, those above the
 * free threshold turn free in the BEM, and the cells that turned free are counted.
 *
 * Same bits as the torch path: it adds (confidence * gain - offset) * 1 where the torch path multiplies that
 * by valid, and skips the +0 it adds elsewhere (the AEM never holds -0; no FMA contraction, -ffp-contract=off). Built with the other kernels by native.py.
 */
#include <stdint.h>

#include "kernel_layout.h"

typedef struct {
    int64_t size, window;       /* maps [B, S, S], window [B, K, K] */
    float free_threshold;
    float evidence_gain, evidence_offset; /* AEM evidence of confidence c: c * gain - offset */
    float *aem;                 /* [B, S, S] in/out */
    uint8_t *bem;               /* [B, S, S] in/out (bool) */
    const float *confidence;    /* [B, K, K] */
    const uint8_t *observed;    /* [B, K, K] (bool) */
    const int64_t *row0, *col0; /* [B]: map cell of the window's first cell */
    int64_t *newly_free;        /* [B] out */
} MapUpdate;

const KernelField *kernel_layout_MapUpdate(void) {
    static const KernelField layout[] = {
        KERNEL_STRUCT(MapUpdate),
        KERNEL_FIELD(MapUpdate, size),
        KERNEL_FIELD(MapUpdate, window),
        KERNEL_FIELD(MapUpdate, free_threshold),
        KERNEL_FIELD(MapUpdate, evidence_gain),
        KERNEL_FIELD(MapUpdate, evidence_offset),
        KERNEL_FIELD(MapUpdate, aem),
        KERNEL_FIELD(MapUpdate, bem),
        KERNEL_FIELD(MapUpdate, confidence),
        KERNEL_FIELD(MapUpdate, observed),
        KERNEL_FIELD(MapUpdate, row0),
        KERNEL_FIELD(MapUpdate, col0),
        KERNEL_FIELD(MapUpdate, newly_free),
        KERNEL_LAYOUT_END,
    };
    return layout;
}

/* Robots [begin, end). */
void update_window(const MapUpdate *u, int64_t begin, int64_t end) {
    const int64_t s = u->size, k = u->window;
    for (int64_t b = begin; b < end; ++b) {
        const int64_t row0 = u->row0[b], col0 = u->col0[b];
        const int64_t i_lo = row0 < 0 ? -row0 : 0, i_hi = row0 + k > s ? s - row0 : k;
        const int64_t j_lo = col0 < 0 ? -col0 : 0, j_hi = col0 + k > s ? s - col0 : k;
        int64_t newly = 0;
        for (int64_t i = i_lo; i < i_hi; ++i) {
            const float *confidence = u->confidence + (b * k + i) * k;
            const uint8_t *observed = u->observed + (b * k + i) * k;
            float *aem = u->aem + (b * s + row0 + i) * s + col0;
            uint8_t *bem = u->bem + (b * s + row0 + i) * s + col0;
            for (int64_t j = j_lo; j < j_hi; ++j) {
                if (!observed[j]) continue;
                aem[j] += confidence[j] * u->evidence_gain - u->evidence_offset;
                const int turns_free = confidence[j] > u->free_threshold && !bem[j];
                newly += turns_free;
                bem[j] |= (uint8_t)turns_free;
            }
        }
        u->newly_free[b] = newly;
    }
}
