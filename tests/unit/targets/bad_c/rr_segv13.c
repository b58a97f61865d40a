/*
 * A C target that is correct except that it segfaults when any origin coordinate is exactly
 * 13.0f: the "crashes on a rare input" case for api.no_crash and the worker isolation.
 * It is rr_example.c with rr_intersect wrapped.
 */
#define rr_intersect rr_example_intersect
#include "../../../../examples/c_intersector/rr_example.c"
#undef rr_intersect

int rr_intersect(void *scene, const float *origins, const float *directions, const float *tmax,
                 int64_t n_rays, float *t_out, int32_t *prim_out, float *b1_out, float *b2_out) {
    for (int64_t i = 0; i < 3 * n_rays; ++i) {
        if (origins[i] == 13.0f) {
            volatile int *null_pointer = 0;
            *null_pointer = 1; /* planted: a real invalid write, not raise(SIGSEGV) */
        }
    }
    return rr_example_intersect(scene, origins, directions, tmax, n_rays, t_out, prim_out,
                                b1_out, b2_out);
}
