/* A small shim over FFmpeg's C API for src/source/av.rs: a decoder that
 * gives 8-bit grey frames with their timestamps, and an encoder that
 * writes BGR or grey frames. FFmpeg's libraries are not linked: their
 * functions are looked up with dlopen/dlsym on first use, under the
 * sonames these headers belong to, so a program that never opens a video
 * never loads them. Every choice (codecs, options, ranges, what an error
 * means) is made by the Rust side; this file only calls FFmpeg.
 *
 * Return codes: 0 or more is success; CW_ERR (-1) is an error whose text is
 * in `err`; the decoder adds CW_END and CW_LOST, the encoder CW_NO_CODEC. */

#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <libavcodec/avcodec.h>
#include <libavdevice/avdevice.h>
#include <libavformat/avformat.h>
#include <libavutil/avutil.h>
#include <libavutil/imgutils.h>
#include <libavutil/pixdesc.h>
#include <libavutil/time.h>
#include <libswscale/swscale.h>

#define CW_ERR (-1)
#define CW_END (-2)
#define CW_LOST (-3)
#define CW_NO_CODEC (-4)

#define STR_(x) #x
#define STR(x) STR_(x)

/* The libraries, in load order, with the sonames of these headers. */
#define LIBS(X)                                                   \
    X(avutil, "libavutil.so." STR(LIBAVUTIL_VERSION_MAJOR))       \
    X(swscale, "libswscale.so." STR(LIBSWSCALE_VERSION_MAJOR))    \
    X(avcodec, "libavcodec.so." STR(LIBAVCODEC_VERSION_MAJOR))    \
    X(avformat, "libavformat.so." STR(LIBAVFORMAT_VERSION_MAJOR))

/* Every function used, with the library it is in. */
#define FUNCS(X)                                                              \
    X(avutil, av_log_set_level) X(avutil, av_strerror)                        \
    X(avutil, av_log_set_callback) X(avutil, av_log_format_line)              \
    X(avutil, av_dict_set) X(avutil, av_dict_free)                            \
    X(avutil, av_frame_alloc) X(avutil, av_frame_free)                        \
    X(avutil, av_frame_unref) X(avutil, av_frame_get_buffer)                  \
    X(avutil, av_frame_make_writable) X(avutil, av_pix_fmt_desc_get)          \
    X(avutil, av_get_pix_fmt) X(avutil, av_gettime_relative)                  \
    X(swscale, sws_getCachedContext) X(swscale, sws_scale)                    \
    X(swscale, sws_freeContext)                                               \
    X(avcodec, avcodec_alloc_context3) X(avcodec, avcodec_free_context)       \
    X(avcodec, avcodec_parameters_to_context)                                 \
    X(avcodec, avcodec_parameters_from_context)                               \
    X(avcodec, avcodec_open2) X(avcodec, avcodec_send_packet)                 \
    X(avcodec, avcodec_receive_frame) X(avcodec, avcodec_send_frame)          \
    X(avcodec, avcodec_receive_packet)                                        \
    X(avcodec, avcodec_find_encoder_by_name)                                  \
    X(avcodec, av_packet_alloc) X(avcodec, av_packet_free)                    \
    X(avcodec, av_packet_unref) X(avcodec, av_packet_rescale_ts)              \
    X(avformat, avformat_network_init) X(avformat, avformat_alloc_context)    \
    X(avformat, avformat_open_input) X(avformat, avformat_close_input)        \
    X(avformat, avformat_find_stream_info) X(avformat, av_find_best_stream)   \
    X(avformat, av_find_input_format) X(avformat, av_read_frame)              \
    X(avformat, avformat_alloc_output_context2)                               \
    X(avformat, avformat_free_context) X(avformat, avformat_new_stream)       \
    X(avformat, avformat_write_header) X(avformat, av_interleaved_write_frame) \
    X(avformat, av_write_trailer) X(avformat, avio_open)                      \
    X(avformat, avio_closep)

static struct {
#define X(lib, fn) typeof(&fn) fn;
    FUNCS(X)
#undef X
    typeof(&avdevice_register_all) avdevice_register_all;
} av;

/* FFmpeg's own messages (errors only), in codewheel's form on stderr:
 * "warning: FFmpeg (tcp): Connection to ... failed: Connection refused". A
 * message the same as the one before (a stream retried every second) is
 * said once, and how often it came when another follows or when the
 * caller flushes (cw_log_flush). */
static pthread_mutex_t log_lock = PTHREAD_MUTEX_INITIALIZER;
static char log_last[600];
static unsigned log_repeats;

static void log_line(void *avcl, int level, const char *fmt, va_list vl) {
    if (level > AV_LOG_ERROR) return;
    char line[512];
    int prefix = 0;
    av.av_log_format_line(avcl, level, fmt, vl, line, sizeof line, &prefix);
    size_t len = strlen(line);
    while (len > 0 && (line[len - 1] == '\n' || line[len - 1] == '\r' || line[len - 1] == ' ')) line[--len] = 0;
    if (len == 0) return;
    const AVClass *cls = avcl ? *(const AVClass **)avcl : NULL;
    const char *name = cls && cls->item_name ? cls->item_name(avcl) : NULL;
    char said[600];
    if (name)
        snprintf(said, sizeof said, " (%s): %s", name, line);
    else
        snprintf(said, sizeof said, ": %s", line);
    pthread_mutex_lock(&log_lock);
    if (strcmp(said, log_last) == 0) {
        log_repeats++;
    } else {
        if (log_repeats > 0) fprintf(stderr, "warning: FFmpeg: the message before came %u more times\n", log_repeats);
        fprintf(stderr, "warning: FFmpeg%s\n", said);
        snprintf(log_last, sizeof log_last, "%s", said);
        log_repeats = 0;
    }
    pthread_mutex_unlock(&log_lock);
}

/* Says how often the last message came again, if it did, and forgets it,
 * so that a run ending on a repeated message (a stream refused until the
 * reconnect budget is spent) still says its count. */
void cw_log_flush(void) {
    pthread_mutex_lock(&log_lock);
    if (log_repeats > 0) fprintf(stderr, "warning: FFmpeg: the message before came %u more times\n", log_repeats);
    log_last[0] = 0;
    log_repeats = 0;
    pthread_mutex_unlock(&log_lock);
}

static void say(char *err, size_t n, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, n, fmt, ap);
    va_end(ap);
}

/* "what: FFmpeg's text for code". */
static int fail(char *err, size_t n, const char *what, int code) {
    char text[256] = "unknown error";
    av.av_strerror(code, text, sizeof text);
    say(err, n, "%s: %s", what, text);
    return CW_ERR;
}

static void *open_lib(const char *dir, const char *soname, char *err, size_t n) {
    char path[4096];
    if (dir && *dir)
        snprintf(path, sizeof path, "%s/%s", dir, soname);
    else
        snprintf(path, sizeof path, "%s", soname);
    /* Lazy binding: FFmpeg and the hundred libraries it links resolve a
     * function on its first call, not all of them at load (23 ms less CPU
     * at every start). The functions the shim calls are looked up with
     * dlsym below, so a missing one is still an error at load. */
    void *h = dlopen(path, RTLD_LAZY | RTLD_LOCAL);
    if (!h) {
        const char *why = dlerror();
        say(err, n, "%s: %s", soname, why ? why : "cannot be loaded");
    }
    return h;
}

/* The major versions of the headers: avutil, swscale, avcodec, avformat, avdevice. */
void cw_av_majors(int out[5]) {
    out[0] = LIBAVUTIL_VERSION_MAJOR;
    out[1] = LIBSWSCALE_VERSION_MAJOR;
    out[2] = LIBAVCODEC_VERSION_MAJOR;
    out[3] = LIBAVFORMAT_VERSION_MAJOR;
    out[4] = LIBAVDEVICE_VERSION_MAJOR;
}

/* Loads libavutil, libswscale, libavcodec and libavformat (from `dir` when
 * it is given, else where the dynamic linker looks). Not thread-safe: the
 * Rust side calls it once. */
int cw_av_load(const char *dir, char *err, size_t n) {
#define X(lib, soname) void *lib = open_lib(dir, soname, err, n); if (!lib) return CW_ERR;
    LIBS(X)
#undef X
#define X(lib, fn)                                              \
    if (!(av.fn = (typeof(av.fn))dlsym(lib, #fn))) {            \
        say(err, n, "%s has no %s", STR(lib), #fn);             \
        return CW_ERR;                                          \
    }
    FUNCS(X)
#undef X
    av.av_log_set_level(AV_LOG_ERROR);
    av.av_log_set_callback(log_line);
    av.avformat_network_init();
    return 0;
}

/* Loads libavdevice (after cw_av_load) and registers its inputs. */
int cw_av_load_device(const char *dir, char *err, size_t n) {
    void *h = open_lib(dir, "libavdevice.so." STR(LIBAVDEVICE_VERSION_MAJOR), err, n);
    if (!h) return CW_ERR;
    if (!(av.avdevice_register_all = (typeof(av.avdevice_register_all))dlsym(h, "avdevice_register_all"))) {
        say(err, n, "libavdevice has no avdevice_register_all");
        return CW_ERR;
    }
    av.avdevice_register_all();
    return 0;
}

/* Key/value pairs (a NULL-terminated list) into a dictionary. */
static AVDictionary *dict_of(const char *const *kv) {
    AVDictionary *d = NULL;
    for (; kv && kv[0] && kv[1]; kv += 2) av.av_dict_set(&d, kv[0], kv[1], 0);
    return d;
}

/* ---- decoding ---- */

typedef struct {
    int width, height;
    double fps_avg, fps_r; /* 0 when not stated */
    int64_t frames;        /* 0 when not stated */
    double duration_s;     /* 0 when not stated */
    double start_s;        /* the stream's first timestamp, 0 when not stated */
    const char *codec;
} cw_info;

typedef struct {
    int width, height;
    double time_s;    /* best-effort timestamp in seconds; NaN when none */
    int has_time;
    int luma_direct;  /* the Y plane is 8-bit grey as it is */
    int full_range;   /* luma 0-255 (JPEG) rather than 16-235 (MPEG) */
    int damaged;      /* the decoder concealed errors in it, or in a frame it is predicted from */
} cw_frame;

typedef struct {
    AVFormatContext *fmt;
    AVCodecContext *codec;
    AVPacket *pkt;
    AVFrame *frame;
    struct SwsContext *sws;
    int stream;
    int64_t timeout_us, deadline;
    int flushing;
    int tainted; /* a damaged frame since the last clean key frame */
} cw_dec;

static int timed_out(void *p) {
    cw_dec *d = p;
    return d->timeout_us > 0 && av.av_gettime_relative() > d->deadline;
}

static void arm(cw_dec *d) { d->deadline = av.av_gettime_relative() + d->timeout_us; }

void cw_dec_close(cw_dec *d) {
    if (!d) return;
    av.sws_freeContext(d->sws);
    av.av_frame_free(&d->frame);
    av.av_packet_free(&d->pkt);
    av.avcodec_free_context(&d->codec);
    if (d->fmt) av.avformat_close_input(&d->fmt);
    memset(d, 0, sizeof *d);
    free(d);
}

static double q2d(AVRational q) { return q.den && q.num ? (double)q.num / q.den : 0.0; }

/* Opens `url` (with the input format `format`, e.g. "video4linux2", when it
 * is not NULL) and the decoder of its best video stream. `options` go to
 * the input; `threads` to the decoder (0: FFmpeg chooses); `slice_threads`
 * keeps frame threading (a frame of delay per thread) out; `timeout_us`
 * (0: none) bounds opening and each read. */
int cw_dec_open(const char *url, const char *format, const char *const *options, int threads, int slice_threads,
                int64_t timeout_us, cw_dec **out, cw_info *info, char *err, size_t n) {
    *out = NULL;
    cw_dec *d = calloc(1, sizeof *d);
    if (!d) return fail(err, n, "out of memory", AVERROR(ENOMEM));
    d->timeout_us = timeout_us;
    const AVInputFormat *in = NULL;
    if (format && !(in = av.av_find_input_format(format))) {
        say(err, n, "this FFmpeg has no %s input", format);
        cw_dec_close(d);
        return CW_ERR;
    }
    if (!(d->fmt = av.avformat_alloc_context())) return cw_dec_close(d), fail(err, n, "out of memory", AVERROR(ENOMEM));
    d->fmt->interrupt_callback.callback = timed_out;
    d->fmt->interrupt_callback.opaque = d;
    AVDictionary *opts = dict_of(options);
    arm(d);
    int r = av.avformat_open_input(&d->fmt, url, in, &opts);
    av.av_dict_free(&opts);
    if (r < 0) {
        d->fmt = NULL; /* freed by avformat_open_input */
        cw_dec_close(d);
        return fail(err, n, r == AVERROR_EXIT ? "timed out opening it" : "cannot open it", r == AVERROR_EXIT ? AVERROR(ETIMEDOUT) : r);
    }
    arm(d);
    if ((r = av.avformat_find_stream_info(d->fmt, NULL)) < 0) return cw_dec_close(d), fail(err, n, "cannot read its streams", r);
    const AVCodec *dec = NULL;
    if ((d->stream = av.av_find_best_stream(d->fmt, AVMEDIA_TYPE_VIDEO, -1, -1, &dec, 0)) < 0)
        return cw_dec_close(d), fail(err, n, "no video stream FFmpeg can decode", d->stream);
    AVStream *st = d->fmt->streams[d->stream];
    if (!(d->codec = av.avcodec_alloc_context3(dec))) return cw_dec_close(d), fail(err, n, "out of memory", AVERROR(ENOMEM));
    if ((r = av.avcodec_parameters_to_context(d->codec, st->codecpar)) < 0) return cw_dec_close(d), fail(err, n, "decoder", r);
    d->codec->thread_count = threads;
    if (slice_threads) d->codec->thread_type = FF_THREAD_SLICE;
    d->codec->pkt_timebase = st->time_base;
    if ((r = av.avcodec_open2(d->codec, dec, NULL)) < 0) return cw_dec_close(d), fail(err, n, "cannot open its decoder", r);
    d->pkt = av.av_packet_alloc();
    d->frame = av.av_frame_alloc();
    if (!d->pkt || !d->frame) return cw_dec_close(d), fail(err, n, "out of memory", AVERROR(ENOMEM));
    info->width = d->codec->width;
    info->height = d->codec->height;
    info->fps_avg = q2d(st->avg_frame_rate);
    info->fps_r = q2d(st->r_frame_rate);
    info->frames = st->nb_frames > 0 ? st->nb_frames : 0;
    info->duration_s = d->fmt->duration != AV_NOPTS_VALUE && d->fmt->duration > 0 ? (double)d->fmt->duration / AV_TIME_BASE
                       : st->duration != AV_NOPTS_VALUE                          ? st->duration * av_q2d(st->time_base)
                                                                                 : 0.0;
    info->start_s = st->start_time != AV_NOPTS_VALUE ? st->start_time * av_q2d(st->time_base) : 0.0;
    info->codec = dec->name;
    *out = d;
    return 0;
}

/* Decodes the next frame: 0 with `f` filled (its pixels then come from
 * cw_dec_grey), CW_END at the end (the decoder flushed), CW_ERR for a
 * packet that did not decode (decoding can go on; `f` then holds only the
 * packet's time), CW_LOST when reading
 * failed (a stream lost or timed out, a file unreadable from here on). */
int cw_dec_next(cw_dec *d, cw_frame *f, char *err, size_t n) {
    for (;;) {
        int r = av.avcodec_receive_frame(d->codec, d->frame);
        if (r == 0) {
            const AVPixFmtDescriptor *desc = av.av_pix_fmt_desc_get(d->frame->format);
            AVStream *st = d->fmt->streams[d->stream];
            int64_t ts = d->frame->best_effort_timestamp;
            f->width = d->frame->width;
            f->height = d->frame->height;
            f->has_time = ts != AV_NOPTS_VALUE;
            f->time_s = f->has_time ? ts * av_q2d(st->time_base) : 0.0;
            f->luma_direct = desc && !(desc->flags & (AV_PIX_FMT_FLAG_RGB | AV_PIX_FMT_FLAG_PAL | AV_PIX_FMT_FLAG_BITSTREAM |
                                                      AV_PIX_FMT_FLAG_HWACCEL)) &&
                             desc->nb_components >= 1 && desc->comp[0].plane == 0 && desc->comp[0].step == 1 &&
                             desc->comp[0].offset == 0 && desc->comp[0].shift == 0 && desc->comp[0].depth == 8;
            /* Damage the decoder concealed (decode_error_flags, or a frame
             * flagged corrupt) spreads to the frames predicted from it, up
             * to the next key frame that is itself whole. */
            int hurt = d->frame->decode_error_flags != 0 || (d->frame->flags & AV_FRAME_FLAG_CORRUPT);
#ifdef AV_FRAME_FLAG_KEY
            int key = (d->frame->flags & AV_FRAME_FLAG_KEY) != 0;
#else
            int key = d->frame->key_frame;
#endif
            if (hurt) d->tainted = 1;
            else if (key) d->tainted = 0;
            f->damaged = hurt || d->tainted;
            f->full_range = d->frame->color_range == AVCOL_RANGE_JPEG || d->frame->format == AV_PIX_FMT_GRAY8 ||
                            d->frame->format == AV_PIX_FMT_YUVJ420P || d->frame->format == AV_PIX_FMT_YUVJ422P ||
                            d->frame->format == AV_PIX_FMT_YUVJ444P || d->frame->format == AV_PIX_FMT_YUVJ440P;
            return 0;
        }
        if (r == AVERROR_EOF) return CW_END;
        if (r != AVERROR(EAGAIN)) return fail(err, n, "cannot decode a frame", r);
        if (d->flushing) return CW_END;
        arm(d);
        r = av.av_read_frame(d->fmt, d->pkt);
        if (r == AVERROR_EOF) {
            d->flushing = 1;
            av.avcodec_send_packet(d->codec, NULL);
            continue;
        }
        if (r < 0) {
            if (r == AVERROR_EXIT && d->timeout_us > 0) {
                say(err, n, "nothing read for %.1f s", d->timeout_us / 1e6);
                return CW_LOST;
            }
            fail(err, n, "cannot read", r);
            return CW_LOST;
        }
        if (d->pkt->stream_index != d->stream) {
            av.av_packet_unref(d->pkt);
            continue;
        }
        int64_t pts = d->pkt->pts != AV_NOPTS_VALUE ? d->pkt->pts : d->pkt->dts;
        double at = pts != AV_NOPTS_VALUE ? pts * av_q2d(d->fmt->streams[d->stream]->time_base) : -1.0;
        r = av.avcodec_send_packet(d->codec, d->pkt);
        av.av_packet_unref(d->pkt);
        if (r < 0 && r != AVERROR(EAGAIN)) {
            char what[64];
            /* With frame threads the error is an earlier packet's: its time is not known. */
            f->has_time = at >= 0 && !(d->codec->active_thread_type & FF_THREAD_FRAME);
            f->time_s = at >= 0 ? at : 0.0;
            if (f->has_time)
                snprintf(what, sizeof what, "the packet at %.3f s does not decode", at);
            else
                snprintf(what, sizeof what, "a frame does not decode");
            return fail(err, n, what, r);
        }
    }
}

/* Limited-range (16-235) luma to full range (0-255), rounded:
 * floor(((y - 16) 510 + 219) / 438), clamped, which is (y - 16) 76306 +
 * 33100 over 2^16 for every 8-bit y (checked against the Rust table of
 * the same formula, every value, on both paths). With AVX2 the arithmetic
 * vectorises, 8 values a multiply (0.7 ms a 1080p frame); without it a
 * table lookup is faster than SSE2's multiply-free arithmetic (1.3 ms
 * against 2.3 ms, gcc -O3). */
static inline uint8_t limited_to_full(unsigned y) {
    unsigned v = ((y > 16 ? y - 16u : 0u) * 76306u + 33100u) >> 16;
    return v > 255 ? 255 : (uint8_t)v;
}

__attribute__((target("avx2"))) static void limited_to_full_avx2(uint8_t *restrict dst, const uint8_t *restrict src, int n) {
    for (int x = 0; x < n; x++) dst[x] = limited_to_full(src[x]);
}

static uint8_t limited_table[256];
static pthread_once_t limited_table_once = PTHREAD_ONCE_INIT;

static void fill_limited_table(void) {
    for (unsigned y = 0; y < 256; y++) limited_table[y] = limited_to_full(y);
}

static void limited_to_full_table(uint8_t *restrict dst, const uint8_t *restrict src, int n) {
    pthread_once(&limited_table_once, fill_limited_table);
    for (int x = 0; x < n; x++) dst[x] = limited_table[src[x]];
}

/* `n` values of `src` to full range into `dst`: vectorised when `vector`
 * and the CPU has AVX2, else by the table. */
void cw_limited_to_full(uint8_t *restrict dst, const uint8_t *restrict src, int n, int vector) {
    if (vector && __builtin_cpu_supports("avx2"))
        limited_to_full_avx2(dst, src, n);
    else
        limited_to_full_table(dst, src, n);
}

/* The frame cw_dec_next gave as 8-bit grey into `dst` (`stride` bytes a
 * row): the Y plane, expanded to full range when `limited`, when the
 * frame's luma is direct, else converted by swscale. */
int cw_dec_grey(cw_dec *d, uint8_t *dst, int stride, int limited, int use_luma, char *err, size_t n) {
    AVFrame *fr = d->frame;
    if (use_luma) {
        for (int y = 0; y < fr->height; y++) {
            const uint8_t *src = fr->data[0] + (ptrdiff_t)y * fr->linesize[0];
            uint8_t *row = dst + (ptrdiff_t)y * stride;
            if (limited)
                cw_limited_to_full(row, src, fr->width, 1);
            else
                memcpy(row, src, fr->width);
        }
    } else {
        d->sws = av.sws_getCachedContext(d->sws, fr->width, fr->height, fr->format, fr->width, fr->height, AV_PIX_FMT_GRAY8,
                                         SWS_BILINEAR, NULL, NULL, NULL);
        if (!d->sws) {
            say(err, n, "swscale cannot convert frames of pixel format %d to grey", fr->format);
            av.av_frame_unref(fr);
            return CW_ERR;
        }
        uint8_t *planes[4] = {dst};
        int strides[4] = {stride};
        av.sws_scale(d->sws, (const uint8_t *const *)fr->data, fr->linesize, 0, fr->height, planes, strides);
    }
    av.av_frame_unref(fr);
    return 0;
}

/* ---- encoding ---- */

typedef struct {
    AVFormatContext *fmt;
    AVCodecContext *codec;
    AVStream *st;
    AVFrame *frame;
    AVPacket *pkt;
    struct SwsContext *sws;
    int64_t next_pts;
    int open; /* the file is open: the trailer is still to be written */
} cw_enc;

void cw_enc_free(cw_enc *e) {
    if (!e) return;
    if (e->fmt && e->fmt->pb) av.avio_closep(&e->fmt->pb);
    av.sws_freeContext(e->sws);
    av.av_frame_free(&e->frame);
    av.av_packet_free(&e->pkt);
    av.avcodec_free_context(&e->codec);
    if (e->fmt) av.avformat_free_context(e->fmt);
    free(e);
}

/* Opens `path` (its muxer chosen by its name) for `w`x`h` frames at
 * fps_num/fps_den with the encoder `codec_name` in `pix_fmt`, a keyframe
 * every `gop` frames, `codec_opts` for the encoder and `mux_opts` for the
 * muxer. CW_NO_CODEC (nothing created) when the encoder is missing or
 * refuses these settings. */
int cw_enc_open(const char *path, const char *codec_name, const char *pix_fmt, int w, int h, int fps_num, int fps_den, int gop,
                const char *const *codec_opts, const char *const *mux_opts, cw_enc **out, char *err, size_t n) {
    *out = NULL;
    const AVCodec *codec = av.avcodec_find_encoder_by_name(codec_name);
    if (!codec) {
        say(err, n, "this FFmpeg has no %s encoder", codec_name);
        return CW_NO_CODEC;
    }
    cw_enc *e = calloc(1, sizeof *e);
    if (!e) return fail(err, n, "out of memory", AVERROR(ENOMEM));
    int r = av.avformat_alloc_output_context2(&e->fmt, NULL, NULL, path);
    if (r < 0 || !e->fmt) return cw_enc_free(e), fail(err, n, "no muxer for this file name", r < 0 ? r : AVERROR(EINVAL));
    if (!(e->st = av.avformat_new_stream(e->fmt, NULL)) || !(e->codec = av.avcodec_alloc_context3(codec)))
        return cw_enc_free(e), fail(err, n, "out of memory", AVERROR(ENOMEM));
    AVCodecContext *c = e->codec;
    c->width = w;
    c->height = h;
    c->time_base = (AVRational){fps_den, fps_num};
    c->framerate = (AVRational){fps_num, fps_den};
    c->pix_fmt = av.av_get_pix_fmt(pix_fmt);
    c->gop_size = gop;
    if (e->fmt->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary *opts = dict_of(codec_opts);
    r = av.avcodec_open2(c, codec, &opts);
    av.av_dict_free(&opts);
    if (r < 0) {
        fail(err, n, codec_name, r);
        cw_enc_free(e);
        return CW_NO_CODEC;
    }
    if ((r = av.avcodec_parameters_from_context(e->st->codecpar, c)) < 0) return cw_enc_free(e), fail(err, n, "encoder", r);
    e->st->time_base = c->time_base;
    e->frame = av.av_frame_alloc();
    e->pkt = av.av_packet_alloc();
    if (!e->frame || !e->pkt) return cw_enc_free(e), fail(err, n, "out of memory", AVERROR(ENOMEM));
    e->frame->format = c->pix_fmt;
    e->frame->width = w;
    e->frame->height = h;
    if ((r = av.av_frame_get_buffer(e->frame, 0)) < 0) return cw_enc_free(e), fail(err, n, "frame buffer", r);
    if ((r = av.avio_open(&e->fmt->pb, path, AVIO_FLAG_WRITE)) < 0) return cw_enc_free(e), fail(err, n, "cannot create it", r);
    opts = dict_of(mux_opts);
    r = av.avformat_write_header(e->fmt, &opts);
    av.av_dict_free(&opts);
    if (r < 0) return cw_enc_free(e), fail(err, n, "cannot write its header", r);
    e->open = 1;
    *out = e;
    return 0;
}

/* Sends `frame` (NULL: the end) to the encoder and writes what comes out. */
static int encode(cw_enc *e, AVFrame *frame, char *err, size_t n) {
    int r = av.avcodec_send_frame(e->codec, frame);
    if (r < 0) return fail(err, n, "the encoder refused a frame", r);
    for (;;) {
        r = av.avcodec_receive_packet(e->codec, e->pkt);
        if (r == AVERROR(EAGAIN) || r == AVERROR_EOF) return 0;
        if (r < 0) return fail(err, n, "cannot encode a frame", r);
        if (e->pkt->duration <= 0) e->pkt->duration = 1; /* one frame: the container's length counts the last */
        av.av_packet_rescale_ts(e->pkt, e->codec->time_base, e->st->time_base);
        e->pkt->stream_index = e->st->index;
        r = av.av_interleaved_write_frame(e->fmt, e->pkt);
        av.av_packet_unref(e->pkt);
        if (r < 0) return fail(err, n, "cannot write a frame", r);
    }
}

/* Appends one frame of `channels` (1: grey, 3: BGR, 4: BGRA) bytes a pixel,
 * `stride` bytes a row. */
int cw_enc_write(cw_enc *e, const uint8_t *data, int stride, int channels, char *err, size_t n) {
    if (!e->open) return say(err, n, "the video is closed"), CW_ERR;
    enum AVPixelFormat src = channels == 1 ? AV_PIX_FMT_GRAY8 : channels == 4 ? AV_PIX_FMT_BGRA : AV_PIX_FMT_BGR24;
    AVCodecContext *c = e->codec;
    e->sws = av.sws_getCachedContext(e->sws, c->width, c->height, src, c->width, c->height, c->pix_fmt, SWS_BILINEAR, NULL, NULL,
                                     NULL);
    if (!e->sws) return say(err, n, "swscale cannot convert these frames"), CW_ERR;
    int r = av.av_frame_make_writable(e->frame);
    if (r < 0) return fail(err, n, "frame buffer", r);
    const uint8_t *planes[4] = {data};
    int strides[4] = {stride};
    av.sws_scale(e->sws, planes, strides, 0, c->height, e->frame->data, e->frame->linesize);
    e->frame->pts = e->next_pts++;
    e->frame->quality = c->global_quality;
    return encode(e, e->frame, err, n);
}

/* Flushes the encoder, writes the trailer and closes the file. */
int cw_enc_finish(cw_enc *e, char *err, size_t n) {
    if (!e->open) return 0;
    e->open = 0;
    int r = encode(e, NULL, err, n);
    int t = av.av_write_trailer(e->fmt);
    int c = av.avio_closep(&e->fmt->pb);
    if (r < 0) return r;
    if (t < 0) return fail(err, n, "cannot write the end of the file", t);
    if (c < 0) return fail(err, n, "cannot close it", c);
    return 0;
}
