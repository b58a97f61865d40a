/*
 * A correct C target that does not compute barycentrics: it leaves b1_out and b2_out
 * untouched, so the loader must discover that it lacks the "barycentrics" capability.
 */
#define rr_intersect rr_example_intersect
#include "../../../../examples/c_intersector/rr_example.c"
#undef rr_intersect

int rr_intersect(void *scene, const float *origins, const float *directions, const float *tmax,
                 int64_t n_rays, float *t_out, int32_t *prim_out, float *b1_out, float *b2_out) {
    (void)b1_out;
    (void)b2_out;
    float *scratch = malloc((size_t)(2 * n_rays + 1) * sizeof(float));
    if (!scratch) return 2;
    int rc = rr_example_intersect(scene, origins, directions, tmax, n_rays, t_out, prim_out,
                                  scratch, scratch + n_rays);
    free(scratch);
    return rc;
}
