/*
 * fuzz_frame.c - libFuzzer target: plim_frame_profile() on arbitrary
 * frames (plim/detect.h), then optionally plim_det_run() on the profile it
 * made, as plim-sensor does with camera frames.
 *
 * Input (missing bytes read as 0):
 *   [0]     flags: bit 0 16-bit pixels (else 8-bit); bit 1 detect on the
 *           profile; bit 2 workspace 4 bytes short (must be
 *           PLIM_E_WORKSPACE); bit 3 stride one pixel short of w (must be
 *           PLIM_E_CONFIG)
 *   [1..2]  w, uint16 little-endian, as given (outside 128..4096 must be
 *           PLIM_E_LENGTH)
 *   [3]     row padding, bytes (even for 16-bit pixels: rows stay 2-byte
 *           aligned, as a camera's are; frame.c reads them as uint16_t)
 *   [4..]   the pixels, row after row: h = what is left / stride rows
 *
 * The pixel block is exactly (h - 1) * stride + w * bytes_per_px bytes
 * (the last row without its padding), the workspace exactly
 * plim_frame_work_bytes(h): AddressSanitizer sees any access past either.
 * Properties checked:
 *  - the return value is PLIM_OK or a documented error, and the
 *    documented one for a bad w, h, stride or workspace;
 *  - on success: rows within 1..h, the slope within the +-3 degrees the
 *    header promises (|tan| <= 1/16 in Q16), |lateral| at most h/2 + w/32
 *    (+1) px: the band centres it is fitted to lie inside the frame;
 *  - the same frame read twice, with profile and workspace filled with
 *    0x00 then 0xFF, gives the same profile and info (every sample
 *    written, no workspace read before it is written).
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_common.h"
#include "plim/detect.h"

#define Q16 65536

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_reader_t r = {data, size};
    const uint8_t flags = fuzz_u8(&r);
    const uint32_t w = fuzz_u16(&r);
    const uint32_t bpp = (flags & 1u) ? 2u : 1u;
    uint32_t pad = fuzz_u8(&r);
    if (bpp == 2u)
        pad &= ~1u;
    const size_t row = (size_t)w * bpp;
    const size_t stride = row + pad;
    if (stride == 0u)
        return 0;
    const uint32_t h = (uint32_t)(r.left / stride);
    if (h == 0u)
        return 0;
    const size_t bytes = (size_t)(h - 1u) * stride + row;
    uint8_t *pixels = malloc(bytes ? bytes : 1u);
    if (!pixels)
        abort();
    memcpy(pixels, r.p, bytes);

    const size_t wb = plim_frame_work_bytes(h);
    const size_t give = (flags & 4u) ? wb - 4u : wb;
    const size_t stride_given = (flags & 8u) ? row - bpp : stride;
    uint32_t *work = malloc(wb ? wb : 1u);
    uint16_t *prof_a = malloc(w ? (size_t)w * 2u : 1u);
    uint16_t *prof_b = malloc(w ? (size_t)w * 2u : 1u);
    if (!work || !prof_a || !prof_b)
        abort();

    plim_frame_info_t ia, ib;
    memset(&ia, 0, sizeof ia);
    memset(&ib, 0, sizeof ib);
    memset(work, 0x00, wb);
    memset(prof_a, 0x00, (size_t)w * 2u);
    const int rc = plim_frame_profile(pixels, bpp, w, h, stride_given, prof_a, work, give, &ia);
    memset(work, 0xFF, wb);
    memset(prof_b, 0xFF, (size_t)w * 2u);
    const int rc2 = plim_frame_profile(pixels, bpp, w, h, stride_given, prof_b, work, give, &ib);

    FUZZ_CHECK(rc == PLIM_OK || rc == PLIM_E_LENGTH || rc == PLIM_E_WORKSPACE ||
               rc == PLIM_E_CONFIG || rc == PLIM_E_FLAT);
    FUZZ_CHECK(rc == rc2);
    if (w < PLIM_DET_MIN_SAMPLES || w > PLIM_DET_MAX_SAMPLES || h < PLIM_FRAME_MIN_ROWS)
        FUZZ_CHECK(rc == PLIM_E_LENGTH);
    else if (flags & 8u)
        FUZZ_CHECK(rc == PLIM_E_CONFIG);
    else if (flags & 4u)
        FUZZ_CHECK(rc == PLIM_E_WORKSPACE);
    else
        FUZZ_CHECK(rc == PLIM_OK || rc == PLIM_E_FLAT);

    if (rc == PLIM_OK) {
        FUZZ_CHECK(memcmp(prof_a, prof_b, (size_t)w * 2u) == 0);
        FUZZ_CHECK(memcmp(&ia, &ib, sizeof ia) == 0);
        FUZZ_CHECK(ia.rows >= 1u && ia.rows <= h);
        FUZZ_CHECK(ia.tan_q16 <= Q16 / 16 && ia.tan_q16 >= -Q16 / 16);
        /* the strips' band centres lie inside the frame and the line's slope
         * within 1/16: at the centre column it is at most h/2 + w/32 from H/2 */
        const int64_t lat = ia.lateral_q16 < 0 ? -(int64_t)ia.lateral_q16 : ia.lateral_q16;
        FUZZ_CHECK(lat <= ((int64_t)h * Q16) / 2 + ((int64_t)w * Q16) / 32 + Q16);
        if (flags & 2u) {
            plim_det_config_t cfg;
            plim_det_config_default(&cfg, &plim_seq_default);
            const size_t dwb = plim_det_work_bytes(w);
            void *dwork = malloc(dwb);
            if (!dwork)
                abort();
            plim_det_result_t res;
            const int drc = plim_det_run(&cfg, prof_a, w, dwork, dwb, &res);
            free(dwork);
            FUZZ_CHECK(drc == PLIM_OK || drc == PLIM_E_FLAT || drc == PLIM_E_SATURATED);
            FUZZ_CHECK(res.valid == (res.status == PLIM_DET_OK));
        }
    }
    free(pixels);
    free(work);
    free(prof_a);
    free(prof_b);
    return 0;
}
