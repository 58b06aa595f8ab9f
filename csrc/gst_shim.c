/* A GStreamer appsink reader for src/source/gst.rs: runs a pipeline given
 * in gst-launch syntax that ends in an appsink, asks the appsink for 8-bit
 * grey or RGB (video/x-raw,format={GRAY8,RGB}: a videoconvert before it
 * keeps grey video grey and turns colour video into RGB, which the Rust side
 * makes grey with OpenCV's weights) and pulls its frames with a timeout.
 *
 * Why not GRAY8 alone: videoconvert makes GRAY8 of YUV video by copying its
 * Y plane as it is, so a camera's limited-range video (Y from 16 to 235)
 * would read with less contrast than the full-range grey OpenCV gives.
 *
 * GStreamer is not linked: libgstreamer-1.0.so.0 and libgstapp-1.0.so.0 are
 * loaded with dlopen at the first pipeline, so a program that reads no
 * pipeline never loads them. The headers give the functions' types (the
 * X-macro list below); every call goes through a pointer found by dlsym.
 * The GLib and GObject functions used are found through the GStreamer
 * library's handle, which has them as dependencies.
 *
 * Errors come back as text in the caller's buffer: GStreamer's own message
 * (the GError of the parser, or the bus's first error message with the
 * last line of its debug text). */
#define GST_DISABLE_MINIOBJECT_INLINE_FUNCTIONS 1
#include <dlfcn.h>
#include <gst/app/gstappsink.h>
#include <gst/gst.h>
#include <gst/video/gstvideometa.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The functions used, by the library whose handle finds them. */
#define CW_GST_FUNCTIONS(X)             \
    X(gst, gst_init_check)              \
    X(gst, gst_parse_launch)            \
    X(gst, gst_bin_get_type)            \
    X(gst, gst_bin_iterate_sinks)       \
    X(gst, gst_iterator_next)           \
    X(gst, gst_iterator_resync)         \
    X(gst, gst_iterator_free)           \
    X(gst, gst_element_set_state)       \
    X(gst, gst_element_get_bus)         \
    X(gst, gst_bus_pop_filtered)        \
    X(gst, gst_message_parse_error)     \
    X(gst, gst_object_ref)              \
    X(gst, gst_object_unref)            \
    X(gst, gst_mini_object_unref)       \
    X(gst, gst_caps_from_string)        \
    X(gst, gst_caps_get_structure)      \
    X(gst, gst_structure_get_int)       \
    X(gst, gst_structure_get_string)    \
    X(gst, gst_sample_get_buffer)       \
    X(gst, gst_sample_get_caps)         \
    X(gst, gst_buffer_map)              \
    X(gst, gst_buffer_unmap)            \
    X(gst, gst_buffer_get_meta)         \
    X(gst, g_type_from_name)            \
    X(gst, g_type_check_instance_is_a)  \
    X(gst, g_value_get_object)          \
    X(gst, g_value_unset)               \
    X(gst, g_error_free)                \
    X(gst, g_free)                      \
    X(app, gst_app_sink_get_type)       \
    X(app, gst_app_sink_set_caps)       \
    X(app, gst_app_sink_try_pull_sample) \
    X(app, gst_app_sink_is_eos)

#define CW_POINTER(lib, name) static typeof(&name) p_##name;
CW_GST_FUNCTIONS(CW_POINTER)
#undef CW_POINTER

/* What the pull returns (src/source/gst.rs has the same numbers). */
enum { CW_GST_ERROR = -1, CW_GST_TIMEOUT = 0, CW_GST_FRAME = 1, CW_GST_EOS = 2 };

/* How long one wait for a sample lasts before the bus is looked at again:
 * an upstream error does not wake the appsink, so a long timeout is waited
 * in slices of this, and an error is seen within one of them. */
#define CW_GST_SLICE_NS (20 * GST_MSECOND)

typedef struct {
    GstElement *pipeline;
    GstElement *sink;
    GstBus *bus;
    GstSample *sample; /* the frame last pulled, until it is copied */
    int width, height, channels;
} cw_gst;

/* One frame's size and time, filled by cw_gst_pull. */
typedef struct {
    int32_t width;
    int32_t height;
    int32_t channels; /* 1: GRAY8; 3: RGB */
    int64_t pts_ns; /* the buffer's presentation time, or -1 when it has none */
} cw_gst_frame;

static pthread_once_t load_once = PTHREAD_ONCE_INIT;
static char load_error[512];

static void say(char *err, size_t len, const char *fmt, ...) {
    if (!err || len == 0) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, len, fmt, ap);
    va_end(ap);
}

static void load(void) {
    void *gst = dlopen("libgstreamer-1.0.so.0", RTLD_NOW | RTLD_LOCAL);
    void *app = gst ? dlopen("libgstapp-1.0.so.0", RTLD_NOW | RTLD_LOCAL) : NULL;
    if (!gst || !app) {
        snprintf(load_error, sizeof load_error,
                 "GStreamer pipelines need libgstreamer-1.0.so.0 and libgstapp-1.0.so.0 "
                 "(Debian: libgstreamer1.0-0 gstreamer1.0-plugins-base): %s",
                 dlerror());
        return;
    }
#define CW_LOOKUP(lib, name)                                                                          \
    if (!(p_##name = (typeof(&name))dlsym(lib, #name))) {                                             \
        snprintf(load_error, sizeof load_error, "this GStreamer has no %s: %s", #name, dlerror());   \
        return;                                                                                       \
    }
    CW_GST_FUNCTIONS(CW_LOOKUP)
#undef CW_LOOKUP
    GError *gerr = NULL;
    if (!p_gst_init_check(NULL, NULL, &gerr)) {
        snprintf(load_error, sizeof load_error, "GStreamer did not start: %s",
                 gerr && gerr->message ? gerr->message : "gst_init_check failed");
        if (gerr) p_g_error_free(gerr);
        return;
    }
}

/* Loads GStreamer once; 0, or -1 with the reason in err. */
static int loaded(char *err, size_t len) {
    pthread_once(&load_once, load);
    if (load_error[0]) {
        say(err, len, "%s", load_error);
        return -1;
    }
    return 0;
}

/* Whether GStreamer's libraries load and start: 0, or -1 with the reason
 * in err. */
int cw_gst_available(char *err, size_t len) { return loaded(err, len); }

/* The first error message on the bus as "element: message (debug's last
 * line)"; 1 when there was one. */
static int bus_error(cw_gst *g, char *err, size_t len) {
    GstMessage *msg = p_gst_bus_pop_filtered(g->bus, GST_MESSAGE_ERROR);
    if (!msg) return 0;
    GError *gerr = NULL;
    gchar *debug = NULL;
    p_gst_message_parse_error(msg, &gerr, &debug);
    const char *from = GST_MESSAGE_SRC(msg) ? GST_OBJECT_NAME(GST_MESSAGE_SRC(msg)) : NULL;
    const char *last = debug ? strrchr(debug, '\n') : NULL;
    last = last ? last + 1 : debug;
    say(err, len, "%s%s%s%s%s%s", from ? from : "", from ? ": " : "",
        gerr && gerr->message ? gerr->message : "an error", last && *last ? " (" : "", last && *last ? last : "",
        last && *last ? ")" : "");
    if (gerr) p_g_error_free(gerr);
    p_g_free(debug);
    p_gst_mini_object_unref(GST_MINI_OBJECT_CAST(msg));
    return 1;
}

/* The pipeline's appsinks: the one in *sink (a new reference), and how many. */
static int find_appsinks(GstElement *pipeline, GstElement **sink) {
    GType appsink = p_gst_app_sink_get_type();
    GstIterator *it = p_gst_bin_iterate_sinks((GstBin *)pipeline);
    GValue item = G_VALUE_INIT;
    int count = 0;
    for (int done = 0; !done;) {
        switch (p_gst_iterator_next(it, &item)) {
        case GST_ITERATOR_OK: {
            GstElement *el = p_g_value_get_object(&item);
            if (p_g_type_check_instance_is_a((GTypeInstance *)el, appsink)) {
                if (count++ == 0) *sink = p_gst_object_ref(el);
            }
            p_g_value_unset(&item);
            break;
        }
        case GST_ITERATOR_RESYNC:
            if (*sink) p_gst_object_unref(*sink);
            *sink = NULL;
            count = 0;
            p_gst_iterator_resync(it);
            break;
        default:
            done = 1;
        }
    }
    p_gst_iterator_free(it);
    return count;
}

void cw_gst_close(cw_gst *g);

/* Parses and starts `description`; NULL with the reason in err. */
cw_gst *cw_gst_open(const char *description, char *err, size_t len) {
    if (loaded(err, len) != 0) return NULL;
    GError *gerr = NULL;
    GstElement *pipeline = p_gst_parse_launch(description, &gerr);
    if (gerr || !pipeline) {
        say(err, len, "%s", gerr && gerr->message ? gerr->message : "GStreamer could not make this pipeline");
        if (gerr) p_g_error_free(gerr);
        if (pipeline) p_gst_object_unref(pipeline);
        return NULL;
    }
    cw_gst *g = calloc(1, sizeof *g);
    if (!g) {
        p_gst_object_unref(pipeline);
        say(err, len, "out of memory");
        return NULL;
    }
    g->pipeline = pipeline;
    if (!p_g_type_check_instance_is_a((GTypeInstance *)pipeline, p_gst_bin_get_type())) {
        say(err, len, "a pipeline of one element: it needs a source and an appsink (e.g. videotestsrc ! videoconvert ! appsink)");
        cw_gst_close(g);
        return NULL;
    }
    int sinks = find_appsinks(pipeline, &g->sink);
    if (sinks != 1) {
        say(err, len,
            sinks == 0 ? "the pipeline has no appsink to read frames from (end it in `! videoconvert ! appsink`)"
                       : "the pipeline has %d appsinks; one is read",
            sinks);
        cw_gst_close(g);
        return NULL;
    }
    GstCaps *grey = p_gst_caps_from_string("video/x-raw,format=(string){ GRAY8, RGB }");
    p_gst_app_sink_set_caps((GstAppSink *)g->sink, grey);
    p_gst_mini_object_unref(GST_MINI_OBJECT_CAST(grey));
    g->bus = p_gst_element_get_bus(pipeline);
    if (p_gst_element_set_state(pipeline, GST_STATE_PLAYING) == GST_STATE_CHANGE_FAILURE) {
        if (!bus_error(g, err, len)) say(err, len, "the pipeline would not start (GStreamer gave no reason)");
        cw_gst_close(g);
        return NULL;
    }
    return g;
}

/* Waits up to timeout_ns for the next frame: CW_GST_FRAME (its size and
 * time in *frame; cw_gst_copy takes its pixels), CW_GST_EOS, CW_GST_TIMEOUT,
 * or CW_GST_ERROR with the bus's message in err. */
int cw_gst_pull(cw_gst *g, int64_t timeout_ns, cw_gst_frame *frame, char *err, size_t len) {
    if (g->sample) {
        p_gst_mini_object_unref(GST_MINI_OBJECT_CAST(g->sample));
        g->sample = NULL;
    }
    int64_t left = timeout_ns < 0 ? 0 : timeout_ns;
    for (;;) {
        if (bus_error(g, err, len)) return CW_GST_ERROR;
        int64_t slice = left < CW_GST_SLICE_NS ? left : CW_GST_SLICE_NS;
        GstSample *sample = p_gst_app_sink_try_pull_sample((GstAppSink *)g->sink, (GstClockTime)slice);
        if (sample) {
            g->sample = sample;
            break;
        }
        /* A source that fails (e.g. caps not negotiated) posts its error,
         * then sends end-of-stream: the error is the answer. */
        if (p_gst_app_sink_is_eos((GstAppSink *)g->sink)) return bus_error(g, err, len) ? CW_GST_ERROR : CW_GST_EOS;
        left -= slice;
        if (left <= 0) return bus_error(g, err, len) ? CW_GST_ERROR : CW_GST_TIMEOUT;
    }
    GstCaps *caps = p_gst_sample_get_caps(g->sample);
    GstBuffer *buf = p_gst_sample_get_buffer(g->sample);
    GstStructure *s = caps ? p_gst_caps_get_structure(caps, 0) : NULL;
    const char *format = s ? p_gst_structure_get_string(s, "format") : NULL;
    int w = 0, h = 0;
    int channels = !format ? 0 : strcmp(format, "GRAY8") == 0 ? 1 : strcmp(format, "RGB") == 0 ? 3 : 0;
    if (!buf || !s || !p_gst_structure_get_int(s, "width", &w) || !p_gst_structure_get_int(s, "height", &h) || w <= 0 ||
        h <= 0 || !channels) {
        say(err, len, "the appsink gave a sample that is not GRAY8 or RGB video with a size (format %s)",
            format ? format : "none");
        return CW_GST_ERROR;
    }
    g->width = w;
    g->height = h;
    g->channels = channels;
    frame->width = w;
    frame->height = h;
    frame->channels = channels;
    frame->pts_ns = GST_BUFFER_PTS_IS_VALID(buf) ? (int64_t)GST_BUFFER_PTS(buf) : -1;
    return CW_GST_FRAME;
}

/* Copies the frame last pulled into dst (width x height x channels bytes,
 * rows packed), row by row from the buffer's stride: the one its video meta
 * gives, else GStreamer's default for GRAY8 and RGB (rows padded to 4
 * bytes). 0, or -1 with the reason in err. */
int cw_gst_copy(cw_gst *g, uint8_t *dst, size_t dst_len, char *err, size_t len) {
    if (!g->sample) {
        say(err, len, "no frame to copy");
        return -1;
    }
    size_t w = (size_t)g->width * (size_t)g->channels, h = (size_t)g->height;
    if (dst_len < w * h) {
        say(err, len, "a buffer of %zu bytes for a frame of %zu rows of %zu bytes", dst_len, h, w);
        return -1;
    }
    GstBuffer *buf = p_gst_sample_get_buffer(g->sample);
    size_t offset = 0, stride = (w + 3) & ~(size_t)3;
    /* Registered by libgstvideo once a video element has loaded it. */
    GType video_meta_api = p_g_type_from_name("GstVideoMetaAPI");
    GstVideoMeta *meta = video_meta_api ? (GstVideoMeta *)p_gst_buffer_get_meta(buf, video_meta_api) : NULL;
    if (meta) {
        offset = meta->offset[0];
        stride = meta->stride[0] > 0 ? (size_t)meta->stride[0] : stride;
    }
    GstMapInfo map;
    if (!p_gst_buffer_map(buf, &map, GST_MAP_READ)) {
        say(err, len, "the frame's buffer could not be read");
        return -1;
    }
    /* A tightly packed buffer from an element that ignores the default. */
    if (!meta && map.size == w * h) stride = w;
    int ok = map.size >= offset + stride * (h - 1) + w;
    if (ok) {
        for (size_t y = 0; y < h; y++) memcpy(dst + y * w, map.data + offset + y * stride, w);
    } else {
        say(err, len, "%zu rows of %zu bytes in a buffer of %zu bytes (rows %zu apart)", h, w, map.size, stride);
    }
    p_gst_buffer_unmap(buf, &map);
    p_gst_mini_object_unref(GST_MINI_OBJECT_CAST(g->sample));
    g->sample = NULL;
    return ok ? 0 : -1;
}

/* Stops the pipeline (NULL state) and frees everything. */
void cw_gst_close(cw_gst *g) {
    if (!g) return;
    if (g->sample) p_gst_mini_object_unref(GST_MINI_OBJECT_CAST(g->sample));
    if (g->pipeline) p_gst_element_set_state(g->pipeline, GST_STATE_NULL);
    if (g->bus) p_gst_object_unref(g->bus);
    if (g->sink) p_gst_object_unref(g->sink);
    if (g->pipeline) p_gst_object_unref(g->pipeline);
    free(g);
}
