/* Layout reports of the structs the kernels take from Python. native.py compares each with its ctypes mirror
 * when it loads the library (the mirror's size and every field's name and offset), so a struct edited on one
 * side only fails loudly at load instead of passing garbage pointers.
 *
 * A kernel reports struct T with `const KernelField *kernel_layout_T(void)`: an array holding T's name and
 * sizeof, then KERNEL_FIELD(T, f) for each field f in declaration order, then KERNEL_LAYOUT_END. */
#ifndef KERNEL_LAYOUT_H
#define KERNEL_LAYOUT_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    const char *name; /* the struct's, then each field's; NULL ends the array */
    int64_t value;    /* the struct's sizeof, then each field's offsetof */
} KernelField;

#define KERNEL_STRUCT(type) {#type, (int64_t)sizeof(type)}
#define KERNEL_FIELD(type, field) {#field, (int64_t)offsetof(type, field)}
#define KERNEL_LAYOUT_END {NULL, 0}

#endif
