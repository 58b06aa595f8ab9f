/* A thin C shim over the AprilTag 3 library (Debian's libapriltag-dev):
 * the detector's parameters are set here, against the real header, and the
 * detections come back as a flat array, so the Rust side never depends on
 * the layout of AprilTag's structs. */
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <apriltag/common/zarray.h>
#include <stdint.h>
#include <stdlib.h>

typedef struct {
    int32_t id;
    int32_t hamming;
    float decision_margin;
    double center[2];
    double corners[4][2];
} cw_detection;

typedef struct {
    apriltag_detector_t *td;
    apriltag_family_t *tf;
} cw_detector;

cw_detector *cw_apriltag_create(int nthreads, float quad_decimate, float quad_sigma, int refine_edges,
                                double decode_sharpening, int max_hamming) {
    cw_detector *d = calloc(1, sizeof(cw_detector));
    if (!d) return NULL;
    d->tf = tag36h11_create();
    d->td = apriltag_detector_create();
    if (!d->tf || !d->td) return NULL;
    apriltag_detector_add_family_bits(d->td, d->tf, max_hamming);
    d->td->nthreads = nthreads;
    d->td->quad_decimate = quad_decimate;
    d->td->quad_sigma = quad_sigma;
    d->td->refine_edges = refine_edges != 0;
    d->td->decode_sharpening = decode_sharpening;
    return d;
}

void cw_apriltag_destroy(cw_detector *d) {
    if (!d) return;
    if (d->td) apriltag_detector_destroy(d->td);
    if (d->tf) tag36h11_destroy(d->tf);
    free(d);
}

/* Detects tags in an 8-bit grey image; writes at most `max` detections to
 * `out` and returns how many there were (which may be more), or -1.
 * `min_white_black_diff` is the contrast floor of this image: pixels whose
 * neighbourhood spans less are left out of the quad search. */
int cw_apriltag_detect(cw_detector *d, const uint8_t *buf, int width, int height, int stride,
                       int min_white_black_diff, cw_detection *out, int max) {
    if (!d || !buf) return -1;
    d->td->qtp.min_white_black_diff = min_white_black_diff;
    image_u8_t im = {.width = width, .height = height, .stride = stride, .buf = (uint8_t *)buf};
    zarray_t *dets = apriltag_detector_detect(d->td, &im);
    if (!dets) return -1;
    int n = zarray_size(dets);
    for (int i = 0; i < n && i < max; i++) {
        apriltag_detection_t *det;
        zarray_get(dets, i, &det);
        out[i].id = det->id;
        out[i].hamming = det->hamming;
        out[i].decision_margin = det->decision_margin;
        out[i].center[0] = det->c[0];
        out[i].center[1] = det->c[1];
        for (int k = 0; k < 4; k++) {
            out[i].corners[k][0] = det->p[k][0];
            out[i].corners[k][1] = det->p[k][1];
        }
    }
    apriltag_detections_destroy(dets);
    return n;
}
