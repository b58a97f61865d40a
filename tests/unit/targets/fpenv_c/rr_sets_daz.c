/*
 * rr_sets_daz.c: the example watertight intersector (examples/c_intersector/rr_example.c)
 * with one planted defect: rr_intersect switches on flush-to-zero and denormals-are-zero
 * (MXCSR bits 15 and 6) and leaves them on, as a library built with -ffast-math's crtfastmath
 * or one that sets them for speed may. rr_test_set_daz does only that, for tests that need
 * the environment changed without a call into a target. x86-64 only (SSE control register).
 */

#include <xmmintrin.h>

#define rr_intersect rr_example_intersect
#include "../../../../examples/c_intersector/rr_example.c"
#undef rr_intersect

void rr_test_set_daz(void) { _mm_setcsr(_mm_getcsr() | 0x8040u); }

int rr_intersect(void *scene, const float *origins, const float *directions,
                 const float *tmax, int64_t n_rays, float *t_out, int32_t *prim_out,
                 float *b1_out, float *b2_out) {
    rr_test_set_daz();
    return rr_example_intersect(scene, origins, directions, tmax, n_rays, t_out, prim_out,
                                b1_out, b2_out);
}
