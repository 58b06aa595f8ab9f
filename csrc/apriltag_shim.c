/* A thin C shim over the AprilTag 3 library (Debian's libapriltag-dev):
 * the detector's parameters are set here, against the real header, and the
 * detections come back as a flat array, so the Rust side never depends on
 * the layout of AprilTag's structs. */
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <apriltag/common/zarray.h>
#include <pthread.h>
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
} cw_detector;

/* The 36h11 family with its quick-decode table, one for each number of
 * corrected bits (0 to 3), made on first use and kept for the process.
 * The table is AprilTag's hash of every code within that many bits of a
 * tag: 2.3 million 16-byte entries (36 MB) at 2 bits, filled in about
 * 50 ms. AprilTag builds it into the family when a detector first adds
 * it, and only reads it while detecting, so every detector (one per
 * worker thread, and the whole-frame ones) shares it. */
static apriltag_family_t *families[4];
static pthread_mutex_t families_lock = PTHREAD_MUTEX_INITIALIZER;

cw_detector *cw_apriltag_create(int nthreads, float quad_decimate, float quad_sigma, int refine_edges,
                                double decode_sharpening, int max_hamming) {
    if (max_hamming < 0 || max_hamming > 3) return NULL;
    cw_detector *d = calloc(1, sizeof(cw_detector));
    if (!d) return NULL;
    d->td = apriltag_detector_create();
    if (!d->td) {
        free(d);
        return NULL;
    }
    pthread_mutex_lock(&families_lock);
    if (!families[max_hamming]) families[max_hamming] = tag36h11_create();
    apriltag_family_t *tf = families[max_hamming];
    /* The first detector to add the family builds its table. */
    if (tf) apriltag_detector_add_family_bits(d->td, tf, max_hamming);
    pthread_mutex_unlock(&families_lock);
    if (!tf) {
        apriltag_detector_destroy(d->td);
        free(d);
        return NULL;
    }
    d->td->nthreads = nthreads;
    d->td->quad_decimate = quad_decimate;
    d->td->quad_sigma = quad_sigma;
    d->td->refine_edges = refine_edges != 0;
    d->td->decode_sharpening = decode_sharpening;
    return d;
}

void cw_apriltag_destroy(cw_detector *d) {
    if (!d) return;
    if (d->td) {
        /* apriltag_detector_destroy frees the table of every family still
         * added; the shared family's table outlives this detector. */
        zarray_clear(d->td->tag_families);
        apriltag_detector_destroy(d->td);
    }
    free(d);
}

/* Detects tags in an 8-bit grey image; writes at most `max` detections to
 * `out` and returns how many there were (which may be more), -1 on a bad
 * argument or a failed detection, or -2 when libapriltag could not start
 * its worker threads (it then says so on stderr and finds nothing: out of
 * memory or threads, as under `ulimit -v`).
 * `min_white_black_diff` is the contrast floor of this image: pixels whose
 * neighbourhood spans less are left out of the quad search. */
int cw_apriltag_detect(cw_detector *d, const uint8_t *buf, int width, int height, int stride,
                       int min_white_black_diff, cw_detection *out, int max) {
    if (!d || !buf) return -1;
    d->td->qtp.min_white_black_diff = min_white_black_diff;
    image_u8_t im = {.width = width, .height = height, .stride = stride, .buf = (uint8_t *)buf};
    zarray_t *dets = apriltag_detector_detect(d->td, &im);
    if (!dets) return -1;
    if (!d->td->wp) {
        /* apriltag_detector_detect returns an empty list when its worker
         * pool cannot be made: that is no "no tags". */
        apriltag_detections_destroy(dets);
        return -2;
    }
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

/* The number of tags in the 36h11 family (valid ids are 0 .. n-1). */
int cw_tag36h11_count(void) {
    apriltag_family_t *tf = tag36h11_create();
    if (!tf) return -1;
    int n = (int)tf->ncodes;
    tag36h11_destroy(tf);
    return n;
}

/* Draws tag36h11 `id` as AprilTag itself does (apriltag_to_image: the image
 * that AprilRobotics/apriltag-imgs holds, row 0 at the top as printed,
 * 0 black, 255 white, its white ring included) into `out`, row major.
 * Returns the image's side in pixels (10 for 36h11), or -1 when `id` is not
 * in the family or the side squared exceeds `max`. */
int cw_tag36h11_image(int id, uint8_t *out, int max) {
    apriltag_family_t *tf = tag36h11_create();
    if (!tf) return -1;
    if (id < 0 || (uint32_t)id >= tf->ncodes) {
        tag36h11_destroy(tf);
        return -1;
    }
    image_u8_t *im = apriltag_to_image(tf, id);
    tag36h11_destroy(tf);
    if (!im) return -1;
    int side = im->width;
    int ok = im->height == side && side * side <= max;
    if (ok)
        for (int y = 0; y < side; y++)
            for (int x = 0; x < side; x++) out[y * side + x] = im->buf[y * im->stride + x];
    /* libapriltag does not export image_u8_destroy; it frees exactly these
     * two blocks, both from calloc (common/image_u8.c). */
    free(im->buf);
    free(im);
    return ok ? side : -1;
}

/* AprilTag's own pose estimate (estimate_tag_pose: the homography, then
 * orthogonal iteration, and the better of the two minima), as a baseline.
 * `corners` are AprilTag's p[0..3] on an undistorted pinhole image, `h`
 * the row-major homography from tag coordinates (-1..1, AprilTag's
 * (-1,1) -> p[0], (1,1) -> p[1], (1,-1) -> p[2], (-1,-1) -> p[3]) to
 * pixels. Writes AprilTag's tag frame (x right, y down, z into the tag):
 * `r` row-major, `t` in metres. Returns the object-space error, or -1.
 * libapriltag exports neither matd_create nor matd_destroy; a matd_t is
 * one calloc block (its data a flexible array), so it is made and freed
 * here as such. */
#include <apriltag/apriltag_pose.h>
double cw_estimate_tag_pose(const double corners[4][2], const double h[9], double tagsize,
                            double fx, double fy, double cx, double cy, double r[9], double t[3]) {
    matd_t *hm = calloc(1, sizeof(matd_t) + 9 * sizeof(double));
    if (!hm) return -1;
    hm->nrows = 3;
    hm->ncols = 3;
    for (int i = 0; i < 9; i++) hm->data[i] = h[i];
    apriltag_detection_t det = {0};
    det.H = hm;
    for (int k = 0; k < 4; k++) {
        det.p[k][0] = corners[k][0];
        det.p[k][1] = corners[k][1];
    }
    apriltag_detection_info_t info = {.det = &det, .tagsize = tagsize, .fx = fx, .fy = fy, .cx = cx, .cy = cy};
    apriltag_pose_t pose = {0};
    double err = estimate_tag_pose(&info, &pose);
    free(hm);
    if (!pose.R || !pose.t) {
        free(pose.R);
        free(pose.t);
        return -1;
    }
    for (int i = 0; i < 9; i++) r[i] = pose.R->data[i];
    for (int i = 0; i < 3; i++) t[i] = pose.t->data[i];
    free(pose.R);
    free(pose.t);
    return err;
}
