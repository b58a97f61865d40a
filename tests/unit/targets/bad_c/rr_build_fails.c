/* A library whose rr_build always returns NULL: the target does not build. */
#include <stdint.h>
#include <stddef.h>

void *rr_build(const float *v, int64_t nv, const int32_t *f, int64_t nf) {
    (void)v;
    (void)nv;
    (void)f;
    (void)nf;
    return NULL;
}
int rr_intersect(void *s, const float *o, const float *d, const float *tm, int64_t n, float *t,
                 int32_t *p, float *b1, float *b2) {
    (void)s; (void)o; (void)d; (void)tm; (void)n; (void)t; (void)p; (void)b1; (void)b2;
    return 1;
}
void rr_release(void *s) { (void)s; }
