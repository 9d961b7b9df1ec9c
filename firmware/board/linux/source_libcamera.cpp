/*
 * source_libcamera.cpp - the board's camera as a plim frame source, through the
 * libcamera C++ API as Debian bookworm packages it (0.0.3). Implements
 * plim_src_libcamera_open() from source.h. Frames are handed out zero-copy from
 * plane 0 of the camera's buffer: 8-bit greyscale (mono R8, or the Y plane of
 * NV12/YUV420/...) or uint16 (mono R10/R12, which libcamera delivers unpacked,
 * little-endian; values 0..1023 / 0..4095).
 *
 * arg grammar (the text after "libcamera:", "" when absent):
 *   arg    := [CAMERA] {"," KEY "=" VALUE}
 *   CAMERA := a libcamera camera id (as `cam -l` lists it), or an index 0,1,..
 *             into the camera list; absent = the first camera
 *   KEY    := w=PIXELS | h=PIXELS   requested frame size (the camera may adjust
 *                                   it; next() reports the size delivered)
 *           | exposure_us=US        fixed exposure time, us (AE turned off)
 *   e.g. "", "1", "0,w=1280,h=800", "/base/soc/i2c0mux/i2c@1/ov9281@60,exposure_us=200"
 *
 * Formats, best first: R8, R10, R12 (asked for with the Raw stream role), then
 * NV12, NV21, YUV420, YVU420, NV16, NV61, YUV422 (VideoRecording role). Bayer,
 * packed (CSI2P), interleaved (YUYV) and RGB formats are never chosen.
 * One Request per buffer; next() requeues the one it handed out last time
 * (ReuseBuffers). libcamera allows one CameraManager per process, hence one
 * libcamera source at a time. No C++ exception crosses the C boundary.
 */
#include "source.h"

#include <libcamera/libcamera.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "R10/R12 buffers are handed out as-is (little-endian uint16): port needed"
#endif

using namespace libcamera;

namespace {

struct Fmt {
    PixelFormat pf;
    uint32_t bpp; /* bytes per sample of plane 0 */
};
const Fmt kFormats[] = {
    /* best first */
    {formats::R8, 1},   {formats::R10, 2},    {formats::R12, 2},    {formats::NV12, 1},
    {formats::NV21, 1}, {formats::YUV420, 1}, {formats::YVU420, 1}, {formats::NV16, 1},
    {formats::NV61, 1}, {formats::YUV422, 1},
};

const Fmt *find_fmt(const PixelFormat &pf)
{
    for (const Fmt &f : kFormats)
        if (f.pf == pf)
            return &f;
    return nullptr;
}

std::atomic<bool> g_open{false}; /* a libcamera source (hence a CameraManager) exists */

/* Write a one-line message to err (errlen bytes); returns -1 (PLIM_SRC_ERROR). */
__attribute__((format(printf, 3, 4))) int fail(char *err, size_t errlen, const char *fmt, ...)
{
    if (err && errlen) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, errlen, fmt, ap);
        va_end(ap);
    }
    return -1;
}

/* CLOCK_MONOTONIC now, ns. */
uint64_t mono_ns()
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

struct Opts {
    std::string cam;       /* camera id or index text, "" = the first camera */
    unsigned w = 0, h = 0; /* pixels, 0 = the camera's default */
    long exposure_us = 0;  /* us, 0 = automatic exposure */
};

/* Parse `arg` (grammar above) into *o. Returns 0, or -1 with a message in err. */
int parse_arg(const char *arg, Opts *o, char *err, size_t errlen)
{
    std::string a = arg ? arg : "";
    for (size_t pos = 0, n = 0; pos <= a.size(); n++) {
        size_t comma = std::min(a.find(',', pos), a.size());
        std::string tok = a.substr(pos, comma - pos);
        pos = comma + 1;
        size_t eq = tok.find('=');
        if (n == 0 && eq == std::string::npos) {
            o->cam = tok;
            continue;
        }
        if (tok.empty())
            continue;
        if (eq == std::string::npos)
            return fail(err, errlen, "libcamera: bad option '%s' (want KEY=VALUE)", tok.c_str());
        std::string key = tok.substr(0, eq), val = tok.substr(eq + 1);
        long max = key == "w" || key == "h" ? 65535 : key == "exposure_us" ? 60000000 : 0;
        if (!max)
            return fail(err, errlen, "libcamera: unknown option '%s' (known: w, h, exposure_us)",
                        key.c_str());
        char *end = nullptr;
        errno = 0;
        long v = strtol(val.c_str(), &end, 10);
        if (val.empty() || *end || errno || v < 1 || v > max)
            return fail(err, errlen, "libcamera: bad value for %s: '%s' (want an integer 1..%ld)",
                        key.c_str(), val.c_str(), max);
        if (key == "w")
            o->w = (unsigned)v;
        else if (key == "h")
            o->h = (unsigned)v;
        else
            o->exposure_us = v;
    }
    return 0;
}

struct Mapping {
    void *base = MAP_FAILED;
    size_t len = 0;             /* bytes mapped from offset 0 of the dmabuf */
    const uint8_t *y = nullptr; /* start of plane 0 (Y, or the mono image) */
};

struct Done {
    Request *req;
    uint64_t t_ns; /* CLOCK_MONOTONIC at completion, ns */
};

/* Everything one open camera holds; the destructor releases it in order. */
struct Lc {
    bool owner = false; /* this Lc set g_open */
    std::unique_ptr<CameraManager> cm;
    bool cm_started = false, acquired = false, connected = false, started = false;
    std::shared_ptr<Camera> cam;
    Stream *stream = nullptr;
    std::unique_ptr<FrameBufferAllocator> alloc;
    std::vector<std::unique_ptr<Request>> reqs;
    std::map<const FrameBuffer *, Mapping> maps;
    const Fmt *fmt = nullptr;
    uint32_t w = 0, h = 0;     /* pixels */
    size_t stride = 0;         /* bytes per row of plane 0 */
    uint64_t timeout_ns = 0;   /* next() gives up after this long, ns */
    uint64_t seq = 0;          /* frames handed out so far */
    Request *held = nullptr;   /* handed out by the last next(); requeued by the next */
    std::mutex mu;
    std::condition_variable cv;
    std::deque<Done> done; /* completed, not yet handed out (guarded by mu) */

    /* requestCompleted slot; runs on libcamera's thread. */
    void onComplete(Request *r)
    {
        uint64_t t = mono_ns();
        {
            std::lock_guard<std::mutex> lk(mu);
            done.push_back({r, t});
        }
        cv.notify_one();
    }

    ~Lc()
    {
        if (started)
            cam->stop(); /* completes every queued request as cancelled */
        if (connected)
            cam->requestCompleted.disconnect(this);
        done.clear();
        reqs.clear();
        for (auto &m : maps)
            if (m.second.base != MAP_FAILED)
                munmap(m.second.base, m.second.len);
        if (alloc && stream)
            alloc->free(stream);
        alloc.reset();
        if (acquired)
            cam->release();
        cam.reset(); /* before the manager stops */
        if (cm_started)
            cm->stop();
        cm.reset();
        if (owner)
            g_open = false;
    }
};

/* Choose a role, format and size (o.w x o.h pixels if given) and configure
 * p->cam. Returns 0, or -1 with a message in err. */
int configure(Lc *p, const Opts &o, char *err, size_t errlen)
{
    for (StreamRole role : {StreamRole::Raw, StreamRole::VideoRecording}) {
        std::unique_ptr<CameraConfiguration> cfg = p->cam->generateConfiguration({role});
        if (!cfg || cfg->size() != 1)
            continue;
        StreamConfiguration &sc = cfg->at(0);
        std::vector<PixelFormat> have = sc.formats().pixelformats();
        const Fmt *want = nullptr;
        for (const Fmt &f : kFormats)
            if (!want && std::find(have.begin(), have.end(), f.pf) != have.end())
                want = &f;
        if (!want)
            continue;
        sc.pixelFormat = want->pf;
        if (o.w)
            sc.size.width = o.w;
        if (o.h)
            sc.size.height = o.h;
        sc.bufferCount = std::max(sc.bufferCount, 3u); /* one held by the caller, 2 queued */
        if (cfg->validate() == CameraConfiguration::Invalid || !find_fmt(sc.pixelFormat))
            continue;
        int ret = p->cam->configure(cfg.get());
        if (ret < 0)
            return fail(err, errlen, "libcamera: cannot configure camera %s as %s: %s",
                        p->cam->id().c_str(), sc.toString().c_str(), strerror(-ret));
        p->fmt = find_fmt(sc.pixelFormat);
        p->stream = sc.stream();
        p->w = sc.size.width;
        p->h = sc.size.height;
        p->stride = sc.stride ? sc.stride : (size_t)p->w * p->fmt->bpp;
        return 0;
    }
    return fail(err, errlen, "libcamera: camera %s has no mono (R8/R10/R12) or planar YUV format",
                p->cam->id().c_str());
}

/* plim_source_t::next for libcamera (result codes and buffer lifetime: source.h). */
int lc_next(plim_source_t *s, plim_frame_buf_t *f, char *err, size_t errlen)
{
    try {
        Lc *p = static_cast<Lc *>(s->priv);
        int ret;
        if (Request *r = p->held) {
            p->held = nullptr;
            r->reuse(Request::ReuseBuffers);
            if ((ret = p->cam->queueRequest(r)) < 0)
                return fail(err, errlen, "libcamera: cannot requeue a request: %s", strerror(-ret));
        }
        Done d;
        {
            std::unique_lock<std::mutex> lk(p->mu);
            if (!p->cv.wait_for(lk, std::chrono::nanoseconds(p->timeout_ns),
                                [p] { return !p->done.empty(); }))
                return fail(err, errlen, "libcamera: no frame from the camera for %.1f s",
                            p->timeout_ns * 1e-9);
            d = p->done.front();
            p->done.pop_front();
        }
        p->held = d.req;
        FrameBuffer *fb = d.req->findBuffer(p->stream);
        auto it = fb ? p->maps.find(fb) : p->maps.end();
        if (d.req->status() != Request::RequestComplete || it == p->maps.end() ||
            fb->metadata().status != FrameMetadata::FrameSuccess) {
            fail(err, errlen, "libcamera: frame %u dropped (cancelled or buffer error)",
                 d.req->sequence());
            return PLIM_SRC_BAD;
        }
        const ControlList &md = d.req->metadata();
        std::optional<int64_t> ts = md.get(controls::SensorTimestamp); /* ns, CLOCK_MONOTONIC */
        std::optional<int32_t> ex = md.get(controls::ExposureTime);    /* us */
        uint32_t exp_us = ex && *ex > 0 ? (uint32_t)*ex : 0;
        f->pixels = it->second.y;
        f->stride = p->stride;
        f->w = p->w;
        f->h = p->h;
        f->bytes_per_px = p->fmt->bpp;
        f->exposure_us = exp_us;
        f->exposure_end_ns = ts && *ts > 0 && exp_us ? (uint64_t)*ts + exp_us * 1000ull : d.t_ns;
        f->seq = p->seq++;
        return PLIM_SRC_FRAME;
    } catch (const std::exception &e) {
        return fail(err, errlen, "libcamera: %s", e.what());
    } catch (...) {
        return fail(err, errlen, "libcamera: unexpected error while reading a frame");
    }
}

/* plim_source_t::close for libcamera: stop, free the buffers, release, stop the manager. */
void lc_close(plim_source_t *s)
{
    delete static_cast<Lc *>(s->priv);
    s->priv = nullptr;
}

/* plim_src_libcamera_open without the exception barrier (rate_hz: frames/s). */
int open_impl(plim_source_t *s, const char *arg, double rate_hz, char *err, size_t errlen)
{
    Opts o;
    if (parse_arg(arg, &o, err, errlen) < 0)
        return PLIM_SRC_EUSAGE;
    std::unique_ptr<Lc> p(new Lc);
    if (g_open.exchange(true))
        return fail(err, errlen, "libcamera: a libcamera source is already open");
    p->owner = true;
    setenv("LIBCAMERA_LOG_LEVELS", "*:ERROR", 0); /* hush INFO/WARN unless the user set levels */
    p->cm.reset(new CameraManager);
    int ret = p->cm->start();
    if (ret < 0)
        return fail(err, errlen, "libcamera: cannot start the camera manager: %s", strerror(-ret));
    p->cm_started = true;
    std::vector<std::shared_ptr<Camera>> cams = p->cm->cameras();
    if (cams.empty())
        return fail(err, errlen,
                    "libcamera: no camera found (is the camera connected and enabled?)");
    bool digits = !o.cam.empty() && o.cam.size() < 6 &&
                  o.cam.find_first_not_of("0123456789") == std::string::npos;
    if (o.cam.empty())
        p->cam = cams[0];
    else if (!(p->cam = p->cm->get(o.cam)) && digits && std::stoul(o.cam) < cams.size())
        p->cam = cams[std::stoul(o.cam)];
    if (!p->cam) {
        std::string ids;
        for (size_t i = 0; i < cams.size(); i++)
            ids += (i ? ", " : "") + cams[i]->id();
        return fail(err, errlen, "libcamera: no camera '%s' (have: %s)", o.cam.c_str(),
                    ids.c_str());
    }
    const char *id = p->cam->id().c_str(); /* lives as long as p->cam */
    if ((ret = p->cam->acquire()) < 0)
        return fail(err, errlen, "libcamera: cannot acquire camera %s (in use?): %s", id,
                    strerror(-ret));
    p->acquired = true;
    if (configure(p.get(), o, err, errlen) < 0)
        return -1;

    p->cam->requestCompleted.connect(p.get(), &Lc::onComplete);
    p->connected = true;
    p->alloc.reset(new FrameBufferAllocator(p->cam));
    if ((ret = p->alloc->allocate(p->stream)) < 0)
        return fail(err, errlen, "libcamera: cannot allocate buffers on camera %s: %s", id,
                    strerror(-ret));
    size_t need = p->h ? p->stride * (p->h - 1) + (size_t)p->w * p->fmt->bpp : 0; /* bytes */
    for (const std::unique_ptr<FrameBuffer> &fb : p->alloc->buffers(p->stream)) {
        const FrameBuffer::Plane &pl = fb->planes().at(0);
        size_t off = pl.offset == FrameBuffer::Plane::kInvalidOffset ? 0 : pl.offset;
        if (pl.length < need)
            return fail(err, errlen, "libcamera: camera %s buffer of %u bytes is too small for %s",
                        id, pl.length, p->stream->configuration().toString().c_str());
        Mapping &m = p->maps[fb.get()];
        m.len = off + pl.length;
        m.base = mmap(nullptr, m.len, PROT_READ, MAP_SHARED, pl.fd.get(), 0);
        if (m.base == MAP_FAILED)
            return fail(err, errlen, "libcamera: cannot map a buffer of camera %s: %s", id,
                        strerror(errno));
        m.y = static_cast<const uint8_t *>(m.base) + off;
        std::unique_ptr<Request> r = p->cam->createRequest();
        if (!r || r->addBuffer(p->stream, fb.get()) < 0)
            return fail(err, errlen, "libcamera: cannot create a request on camera %s", id);
        p->reqs.push_back(std::move(r));
    }

    ControlList ctrls(controls::controls);
    const ControlInfoMap &ci = p->cam->controls();
    int64_t period_us = 0; /* frame duration asked for, us */
    if (rate_hz > 0 && ci.count(&controls::FrameDurationLimits)) {
        period_us = (int64_t)(1e6 / rate_hz + 0.5);
        ctrls.set(controls::FrameDurationLimits, {period_us, period_us});
    }
    if (o.exposure_us) {
        if (!ci.count(&controls::ExposureTime))
            return fail(err, errlen, "libcamera: camera %s has no ExposureTime control", id);
        if (ci.count(&controls::AeEnable))
            ctrls.set(controls::AeEnable, false);
        ctrls.set(controls::ExposureTime, (int32_t)o.exposure_us);
    }
    if ((ret = p->cam->start(&ctrls)) < 0)
        return fail(err, errlen, "libcamera: cannot start camera %s: %s", id, strerror(-ret));
    p->started = true;
    for (const std::unique_ptr<Request> &r : p->reqs)
        if ((ret = p->cam->queueRequest(r.get())) < 0)
            return fail(err, errlen, "libcamera: cannot queue a request on camera %s: %s", id,
                        strerror(-ret));
    /* 3 s for a slow first frame, plus 4 frame periods or exposures, ns */
    p->timeout_ns = 3000000000ull + 4000ull * (uint64_t)std::max<int64_t>(period_us, o.exposure_us);

    s->next = lc_next;
    s->close = lc_close;
    s->priv = p.release();
    s->name = "libcamera";
    return 0;
}

} /* namespace */

/* Open the board's camera (arg grammar at the top; rate_hz: frames/s, <= 0 =
 * the camera's default). Returns 0, or -1 with a message in err and *s untouched. */
extern "C" int plim_src_libcamera_open(plim_source_t *s, const char *arg, double rate_hz,
                                       char *err, size_t errlen)
{
    try {
        return open_impl(s, arg, rate_hz, err, errlen);
    } catch (const std::exception &e) {
        return fail(err, errlen, "libcamera: %s", e.what());
    } catch (...) {
        return fail(err, errlen, "libcamera: unexpected error while opening the camera");
    }
}
