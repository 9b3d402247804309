/*
 * fin_host_sizes.c - host builds only: the struct sizes of this compiler, so a ctypes binding can check its layout.
 */
#include <stddef.h>

#include "fin_membership.h"
#include "fin_pipeline.h"

size_t fin_host_sizes(int which);

/* 0: fin_samples, 1: fin_commands, 2: fin_pipeline_state, 3: fin_membership_state, otherwise 0 */
size_t fin_host_sizes(int which) {
    switch (which) {
    case 0:
        return sizeof(fin_samples);
    case 1:
        return sizeof(fin_commands);
    case 2:
        return sizeof(fin_pipeline_state);
    case 3:
        return sizeof(fin_membership_state);
    default:
        return 0;
    }
}
