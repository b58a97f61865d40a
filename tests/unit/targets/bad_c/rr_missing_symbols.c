/* A library that exports rr_build only: the loader must name the two missing symbols. */
#include <stdint.h>
#include <stdlib.h>

void *rr_build(const float *vertices, int64_t n_vertices, const int32_t *faces,
               int64_t n_faces) {
    (void)vertices;
    (void)n_vertices;
    (void)faces;
    (void)n_faces;
    return malloc(1);
}
