/*
 * plim_detect.c - plim-detect: the firmware detector on text profiles
 * (docs/conventions.md section 5), one JSON object per profile line on standard output.
 *
 *   plim-detect [--tape MANIFEST.json | --degree M --id K | --poly 0xHEX]
 *               [--pitch-um P | --pitch-mm P] [limits] [FILE|-]
 *   plim-detect --markers 7[:ID,ID...] [--markers ...] [--len-check N] [FILE|-]
 *   plim-detect --track [--rate HZ] [tracking limits] [tape options] [FILE|-]
 *
 * Every reading goes through the device layer (firmware/device/measure.h,
 * plim_measure_profile() / plim_measure_frame()), as in plim-sensor: one
 * frame path. Without --track each line is a cold start; with it the file
 * is one trajectory (docs/conventions.md section 8): a line may start with
 * t=MICROSECONDS, else frames are 1e6/rate us apart.
 *   plim-detect --version
 *
 * A malformed line gives {"valid": false, "status": "bad_input", ...}, a
 * message on standard error naming the line, and exit status 1 at the end;
 * the other lines are still processed. Bad options: exit status 2 and usage.
 */
#define _POSIX_C_SOURCE 200809L
#define _DEFAULT_SOURCE /* M_PI */
#include <errno.h>
#include <getopt.h>
#include <stdarg.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cJSON.h>

#include "board_io.h"
#include "measure.h"
#include "plim/detect.h"
#include "plim/seq.h"
#include "plim_version.h"

#define MAX_PATTERNS 256u
#define MAX_MARKERS 64u

static const char *prog = "plim-detect";

static void usage(FILE *f)
{
    fprintf(f,
            "usage: %s [--tape MANIFEST.json | --degree M --id K | --poly 0xHEX]\n"
            "                   [--pitch-um UM | --pitch-mm MM] [--min-bits N] [--max-false-log2 X]\n"
            "                   [--max-resid-bits R] [--min-margin N] [--fit-degree D] [FILE|-]\n"
            "       %s --markers FAMILY[:ID,ID,...] [--markers ...] [--len-check N] [FILE|-]\n"
            "       %s --frame [tape options] FRAME.pgm...\n"
            "       %s --track [--rate HZ] [--max-accel MM_S2] [--cold-every N]\n"
            "                   [--max-age-ms MS] [tape options] [FILE|-]\n"
            "       %s --version\n"
            "\n"
            "Reads line profiles (one per line: samples 0..65535 separated by spaces, tabs\n"
            "or commas; empty lines and lines starting with '#' are skipped) and prints one\n"
            "JSON object per profile. Defaults: family 16, ID 0 (0x1002D), pitch 1000 um,\n"
            "standard input. --tape reads family, id/polynomial and pitch_mm/pitch_um from\n"
            "the manifest of `plim tape` (a bad or unknown field is an error); --pitch-um\n"
            "or --pitch-mm (the same pitch in um or mm) overrides its pitch. Marker mode (--markers 7, or 7:0,5,11 for some IDs) prints one\n"
            "JSON object per marker found. --frame reads binary PGM frames (8 or 16 bit;\n"
            "the tape along the rows within +-3 degrees) and adds lateral_px and angle_deg.\n"
            "--track reads the file as one trajectory, each frame decoded against the\n"
            "track of the frames before it (docs/tracking.md): a line may start with\n"
            "t=MICROSECONDS (non-decreasing), else frames are 1e6/HZ us apart (--rate,\n"
            "default 100); limits: --max-accel (mm/s^2, default 20000), --cold-every\n"
            "(frames, default 16), --max-age-ms (default 250). Every object also has t_us,\n"
            "tracking, jump and sigma_um.\n"
            "Exit status: 0, 1 if a line or frame was malformed, 2 for bad options.\n",
            prog, prog, prog, prog, prog);
}

static int fail_usage(const char *fmt, const char *what)
{
    fprintf(stderr, "%s: ", prog);
    fprintf(stderr, fmt, what);
    fputc('\n', stderr);
    usage(stderr);
    return 2;
}

/* Parse an unsigned integer (decimal or 0x hex) within [lo, hi]. */
static int parse_u32(const char *s, uint32_t lo, uint32_t hi, uint32_t *out)
{
    char *end;
    errno = 0;
    if (s == NULL || *s == '\0' || *s == '-')
        return 0;
    unsigned long long v = strtoull(s, &end, 0);
    if (errno != 0 || *end != '\0' || v < lo || v > hi)
        return 0;
    *out = (uint32_t)v;
    return 1;
}

typedef struct options {
    uint32_t degree, id, poly, pitch_um;
    int have_id, have_poly, have_degree, have_pitch, have_pitch_mm;
    const char *tape;
    plim_det_config_t det;
    int32_t max_false_log2_q16;
    uint32_t min_bits, max_resid_q16, min_margin, fit_degree;
    int set_min_bits, set_false, set_resid, set_margin, set_fit;
    plim_marker_pattern_t patterns[MAX_PATTERNS];
    uint32_t npatterns, len_check;
    const char *file;
    int frames, first_frame;
    int track;             /* --track: one trajectory */
    double rate_hz;        /* frames per second where a line has no t= */
    plim_track_config_t tracking;
} options_t;

/* --markers FAMILY or FAMILY:ID,ID,... */
static int add_markers(options_t *o, const char *spec)
{
    char buf[512];
    if (strlen(spec) >= sizeof buf)
        return 0;
    strcpy(buf, spec);
    char *colon = strchr(buf, ':');
    if (colon)
        *colon = '\0';
    uint32_t m;
    if (!parse_u32(buf, PLIM_SEQ_MIN_DEGREE, PLIM_SEQ_MAX_DEGREE, &m))
        return 0;
    uint32_t shipped = plim_seq_shipped_ids(m);
    if (colon == NULL) {
        for (uint32_t id = 0; id < shipped; id++) {
            if (o->npatterns == MAX_PATTERNS)
                return 0;
            plim_marker_pattern_t *p = &o->patterns[o->npatterns++];
            p->degree = m;
            p->id = id;
            (void)plim_seq_poly(m, id, &p->poly);
        }
        return 1;
    }
    for (char *tok = strtok(colon + 1, ","); tok; tok = strtok(NULL, ",")) {
        uint32_t id;
        if (!parse_u32(tok, 0, 0xFFFFFFFFu, &id) || o->npatterns == MAX_PATTERNS)
            return 0;
        plim_marker_pattern_t *p = &o->patterns[o->npatterns];
        if (plim_seq_poly(m, id, &p->poly) != PLIM_OK)
            return 0;
        p->degree = m;
        p->id = id;
        o->npatterns++;
    }
    return 1;
}

/* --- The manifest written by `plim tape` (host/plim/manifest.py reads it by
 * the same rules): family, id and/or polynomial (both: they must agree),
 * pitch_mm and/or pitch_um (both: they must agree; a whole number of um).
 * Every other field must be one plim tape writes: an unknown or malformed
 * field is an error naming the file and the field, never a default. */

#define MANIFEST_MAX 65536u

static const char *const manifest_fields[] = {
    "family", "id", "polynomial", "pitch_mm", "pitch_um",
    "polynomial_binary", "period", "start_bit", "bits", "end_bit", "start_mm", "end_mm",
    "kind", "height_mm", "quiet_mm", "label_every_mm", "tick_every_mm", "overlap_mm",
    "overlap_bits", "min_feature_mm", "outputs", "files", "format", "dpi", "page", "pages",
    "segment_count", "first_segment_own_bits", "segment_own_bits", "rows_per_page",
    "segments_rule", "segments", "joins", "geometry", "repair", "created_by",
    "created_utc",
};

static int manifest_error(const char *path, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));

static int manifest_error(const char *path, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s: --tape %s: ", prog, path);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    return 0;
}

/* A JSON number that is a whole number within [lo, hi]. */
static int json_whole(const cJSON *v, double lo, double hi, uint32_t *out)
{
    if (!cJSON_IsNumber(v))
        return 0;
    const double d = v->valuedouble;
    if (!(d >= lo && d <= hi) || d != floor(d))
        return 0;
    *out = (uint32_t)d;
    return 1;
}

static int close_to(double a, double b)
{
    return fabs(a - b) <= 1e-6 * fmax(1.0, fabs(b));
}

static int read_manifest_json(options_t *o, const char *path, const cJSON *j)
{
    if (!cJSON_IsObject(j))
        return manifest_error(path, "not a JSON object");
    for (const cJSON *it = j->child; it != NULL; it = it->next) {
        size_t k = 0;
        while (k < sizeof manifest_fields / sizeof manifest_fields[0] &&
               strcmp(it->string, manifest_fields[k]) != 0)
            k++;
        if (k == sizeof manifest_fields / sizeof manifest_fields[0])
            return manifest_error(path, "unknown field \"%s\" (not one plim tape writes)",
                                  it->string);
        for (const cJSON *before = j->child; before != it; before = before->next)
            if (strcmp(before->string, it->string) == 0)
                return manifest_error(path, "field \"%s\" given twice", it->string);
    }
    const cJSON *fam = cJSON_GetObjectItemCaseSensitive(j, "family");
    const cJSON *id = cJSON_GetObjectItemCaseSensitive(j, "id");
    const cJSON *poly = cJSON_GetObjectItemCaseSensitive(j, "polynomial");
    const cJSON *mm = cJSON_GetObjectItemCaseSensitive(j, "pitch_mm");
    const cJSON *um = cJSON_GetObjectItemCaseSensitive(j, "pitch_um");

    uint32_t m;
    if (!json_whole(fam, PLIM_SEQ_MIN_DEGREE, PLIM_SEQ_MAX_DEGREE, &m))
        return manifest_error(path, "\"family\" must be an integer degree %u..%u%s",
                              PLIM_SEQ_MIN_DEGREE, PLIM_SEQ_MAX_DEGREE,
                              fam ? "" : " (missing)");
    uint32_t ident = 0, word = 0;
    const uint32_t size = plim_seq_family_size(m);
    if (id && !json_whole(id, 0.0, (double)size - 1.0, &ident))
        return manifest_error(path, "\"id\" must be an ID 0..%u of family %u", size - 1u, m);
    if (poly) {
        const char *t = cJSON_IsString(poly) ? poly->valuestring : NULL;
        if (t == NULL || !(t[0] == '0' && (t[1] == 'x' || t[1] == 'X')) ||
            !parse_u32(t, 1, 0x1FFFFFFu, &word) || plim_seq_is_primitive(m, word) != 1)
            return manifest_error(path,
                                  "\"polynomial\" must be a primitive polynomial of family "
                                  "%u as a string like \"0x1002D\"", m);
    }
    if (!id && !poly)
        return manifest_error(path, "needs \"id\" or \"polynomial\"");
    if (id && poly) {
        uint32_t of_id = 0;
        if (plim_seq_poly(m, ident, &of_id) != PLIM_OK || of_id != word)
            return manifest_error(path,
                                  "\"id\" %u and \"polynomial\" 0x%X disagree (ID %u of "
                                  "family %u is 0x%X)", ident, word, ident, m, of_id);
    }
    o->degree = m;
    o->have_degree = 1;
    if (poly) {
        o->poly = word;
        o->have_poly = 1;
    } else {
        o->id = ident;
        o->have_id = 1;
    }

    if (mm && !cJSON_IsNumber(mm))
        return manifest_error(path, "\"pitch_mm\" must be a number (mm)");
    if (um && !cJSON_IsNumber(um))
        return manifest_error(path, "\"pitch_um\" must be a number (um)");
    const char *name;
    double value;
    if (um) {
        name = "pitch_um";
        value = um->valuedouble;
        if (mm && !close_to(mm->valuedouble * 1000.0, value))
            return manifest_error(path, "\"pitch_mm\" %g and \"pitch_um\" %g disagree",
                                  mm->valuedouble, value);
    } else if (mm) {
        name = "pitch_mm";
        value = mm->valuedouble * 1000.0;
    } else if (o->have_pitch) { /* --pitch-um / --pitch-mm gives it */
        return 1;
    } else {
        return manifest_error(path, "no pitch: needs \"pitch_mm\" (mm) or \"pitch_um\" (um)");
    }
    if (!(value >= 1.0 && value <= 100000.0))
        return manifest_error(path, "\"%s\" must be 1..100000 um (got %g um)", name, value);
    if (!close_to(value, floor(value + 0.5)))
        return manifest_error(path, "\"%s\" must be a whole number of um (got %g um)", name,
                              value);
    if (!o->have_pitch) /* --pitch-um / --pitch-mm wins */
        o->pitch_um = (uint32_t)floor(value + 0.5);
    return 1;
}

static int read_manifest(options_t *o, const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return manifest_error(path, "%s", strerror(errno));
    static char text[MANIFEST_MAX + 2u];
    const size_t len = fread(text, 1, MANIFEST_MAX + 1u, f);
    const int failed = ferror(f);
    fclose(f);
    if (failed)
        return manifest_error(path, "cannot read it");
    if (len > MANIFEST_MAX)
        return manifest_error(path, "larger than %u KiB, not a tape manifest",
                              MANIFEST_MAX / 1024u);
    text[len] = '\0';
    if (strlen(text) != len)
        return manifest_error(path, "not valid JSON (a NUL byte)");
    cJSON *j = cJSON_Parse(text);
    if (j == NULL)
        return manifest_error(path, "not valid JSON");
    const int ok = read_manifest_json(o, path, j);
    cJSON_Delete(j);
    return ok;
}

static void print_null_reading(long lineno, const char *status)
{
    printf("{\"line\": %ld, \"valid\": false, \"status\": \"%s\", \"position_um\": null, "
           "\"bit_index\": null, \"ppb\": null, \"direction\": null, \"quality\": 0, "
           "\"bits\": 0, \"errors\": 0, \"tracking\": false, \"jump\": false, "
           "\"sigma_um\": null}\n",
           lineno, status);
}

/* The fields every reading prints, after "line" or "frame". */
static void print_fields(const plim_reading_t *r, uint32_t pitch_um)
{
    printf("\"valid\": %s, \"status\": \"%s\", ", r->valid ? "true" : "false",
           plim_det_status_name(r->status));
    if (r->valid)
        printf("\"position_um\": %.3f, \"bit_index\": %ld, ", (double)r->position_nm / 1000.0,
               (long)(r->position_q16 >> 16));
    else
        printf("\"position_um\": null, \"bit_index\": null, ");
    if (r->ppb_q16)
        printf("\"ppb\": %.4f, \"direction\": \"%s\", ", r->ppb_q16 / 65536.0,
               r->reverse ? "reverse" : "forward");
    else
        printf("\"ppb\": null, \"direction\": null, ");
    printf("\"quality\": %.3f, \"bits\": %u, \"errors\": %u, \"edges\": %u, "
           "\"resid_bits\": %.4f, \"false_log2\": %.2f, \"margin\": %u, \"t_us\": %llu, "
           "\"tracking\": %s, \"jump\": %s, ",
           r->quality_q16 / 65536.0, r->bits, r->errors, r->edges, r->resid_q16 / 65536.0,
           r->false_log2_q16 / 65536.0, r->margin, (unsigned long long)r->t_us,
           r->tracking ? "true" : "false", r->jump ? "true" : "false");
    if (r->valid)
        printf("\"sigma_um\": %.4f", r->sigma_nm / 1000.0);
    else
        printf("\"sigma_um\": null");
    if (!r->valid && r->ppb_q16 && r->candidate)
        printf(", \"candidate_um\": %.3f", (double)r->position_nm / 1000.0);
    (void)pitch_um;
}

static void print_reading(long lineno, const plim_reading_t *r, uint32_t pitch_um)
{
    printf("{\"line\": %ld, ", lineno);
    print_fields(r, pitch_um);
    printf("}\n");
}

static void print_markers(long lineno, const plim_marker_t *mk, uint32_t count)
{
    for (uint32_t i = 0; i < count; i++)
        printf("{\"line\": %ld, \"id\": %u, \"degree\": %u, \"direction\": \"%s\", "
               "\"first_sample\": %u, \"last_sample\": %u, \"bits\": %u, \"ppb\": %.4f}\n",
               lineno, mk[i].id, mk[i].degree, mk[i].reverse ? "reverse" : "forward",
               mk[i].first, mk[i].last, mk[i].bits, mk[i].ppb_q16 / 65536.0);
}

static int parse_options(int argc, char **argv, options_t *o)
{
    enum { O_TAPE = 1, O_DEGREE, O_ID, O_POLY, O_PITCH, O_PITCH_MM, O_MARKERS, O_LEN,
           O_MINBITS, O_FALSE, O_RESID, O_MARGIN, O_FIT, O_FRAME, O_HELP, O_VERSION, O_TRACK,
           O_RATE, O_ACCEL, O_COLD, O_AGE };
    static const struct option longopts[] = {
        {"tape", required_argument, NULL, O_TAPE},
        {"degree", required_argument, NULL, O_DEGREE},
        {"id", required_argument, NULL, O_ID},
        {"poly", required_argument, NULL, O_POLY},
        {"pitch-um", required_argument, NULL, O_PITCH},
        {"pitch-mm", required_argument, NULL, O_PITCH_MM},
        {"markers", required_argument, NULL, O_MARKERS},
        {"len-check", required_argument, NULL, O_LEN},
        {"min-bits", required_argument, NULL, O_MINBITS},
        {"max-false-log2", required_argument, NULL, O_FALSE},
        {"max-resid-bits", required_argument, NULL, O_RESID},
        {"min-margin", required_argument, NULL, O_MARGIN},
        {"fit-degree", required_argument, NULL, O_FIT},
        {"frame", no_argument, NULL, O_FRAME},
        {"help", no_argument, NULL, O_HELP},
        {"version", no_argument, NULL, O_VERSION},
        {"track", no_argument, NULL, O_TRACK},
        {"rate", required_argument, NULL, O_RATE},
        {"max-accel", required_argument, NULL, O_ACCEL},
        {"cold-every", required_argument, NULL, O_COLD},
        {"max-age-ms", required_argument, NULL, O_AGE},
        {NULL, 0, NULL, 0},
    };
    int opt;
    while ((opt = getopt_long(argc, argv, "h", longopts, NULL)) != -1) {
        char *end;
        double x;
        switch (opt) {
        case O_TAPE: o->tape = optarg; break;
        case O_DEGREE:
            if (!parse_u32(optarg, PLIM_SEQ_MIN_DEGREE, PLIM_SEQ_MAX_DEGREE, &o->degree))
                return fail_usage("--degree must be 7..24 (got '%s')", optarg);
            o->have_degree = 1;
            break;
        case O_ID:
            if (!parse_u32(optarg, 0, 0xFFFFFFFFu, &o->id))
                return fail_usage("--id must be an ID of the family (got '%s')", optarg);
            o->have_id = 1;
            break;
        case O_POLY:
            if (!parse_u32(optarg, 1, 0x1FFFFFFu, &o->poly))
                return fail_usage("--poly must be a polynomial word like 0x1002D (got '%s')",
                                  optarg);
            o->have_poly = 1;
            break;
        case O_PITCH:
            if (o->have_pitch_mm)
                return fail_usage("%s", "give --pitch-um or --pitch-mm, not both");
            if (!parse_u32(optarg, 1, 100000u, &o->pitch_um))
                return fail_usage("--pitch-um must be 1..100000 (got '%s')", optarg);
            o->have_pitch = 1;
            break;
        case O_PITCH_MM:
            if (o->have_pitch && !o->have_pitch_mm)
                return fail_usage("%s", "give --pitch-um or --pitch-mm, not both");
            x = strtod(optarg, &end) * 1000.0;
            if (end == optarg || *end != '\0' || !(x >= 1.0 && x <= 100000.0) ||
                !close_to(x, floor(x + 0.5)))
                return fail_usage("--pitch-mm must be 0.001..100, a whole number of um "
                                  "(got '%s')", optarg);
            o->pitch_um = (uint32_t)floor(x + 0.5);
            o->have_pitch = o->have_pitch_mm = 1;
            break;
        case O_MARKERS:
            if (!add_markers(o, optarg))
                return fail_usage("--markers must be FAMILY (7..24, shipped IDs) or "
                                  "FAMILY:ID,ID,... (got '%s')", optarg);
            break;
        case O_LEN:
            if (!parse_u32(optarg, 8, 4096, &o->len_check))
                return fail_usage("--len-check must be 8..4096 bits (got '%s')", optarg);
            break;
        case O_MINBITS:
            if (!parse_u32(optarg, 7, 2056, &o->min_bits))
                return fail_usage("--min-bits must be 7..2056 (got '%s')", optarg);
            o->set_min_bits = 1;
            break;
        case O_FALSE:
            x = strtod(optarg, &end);
            if (*end != '\0' || !(x <= 0.0 && x >= -1000.0))
                return fail_usage("--max-false-log2 must be -1000..0 (got '%s')", optarg);
            o->max_false_log2_q16 = (int32_t)(x * 65536.0);
            o->set_false = 1;
            break;
        case O_RESID:
            x = strtod(optarg, &end);
            if (*end != '\0' || !(x > 0.0 && x <= 1.0))
                return fail_usage("--max-resid-bits must be in (0, 1] (got '%s')", optarg);
            o->max_resid_q16 = (uint32_t)(x * 65536.0);
            o->set_resid = 1;
            break;
        case O_MARGIN:
            if (!parse_u32(optarg, 0, 1000, &o->min_margin))
                return fail_usage("--min-margin must be 0..1000 (got '%s')", optarg);
            o->set_margin = 1;
            break;
        case O_FIT:
            if (!parse_u32(optarg, 1, 5, &o->fit_degree))
                return fail_usage("--fit-degree must be 1..5 (got '%s')", optarg);
            o->set_fit = 1;
            break;
        case O_FRAME: o->frames = 1; break;
        case O_TRACK: o->track = 1; break;
        case O_RATE:
            x = strtod(optarg, &end);
            if (end == optarg || *end != '\0' || !(x >= 0.01 && x <= 100000.0))
                return fail_usage("--rate must be 0.01..100000 frames per second (got '%s')",
                                  optarg);
            o->rate_hz = x;
            break;
        case O_ACCEL:
            if (!parse_u32(optarg, 100, 1000000, &o->tracking.max_accel_mm_s2))
                return fail_usage("--max-accel must be 100..1000000 mm/s^2 (got '%s')", optarg);
            break;
        case O_COLD:
            if (!parse_u32(optarg, 1, 100000, &o->tracking.cold_every))
                return fail_usage("--cold-every must be 1..100000 frames (got '%s')", optarg);
            break;
        case O_AGE: {
            uint32_t ms;
            if (!parse_u32(optarg, 1, 3600000, &ms))
                return fail_usage("--max-age-ms must be 1..3600000 (got '%s')", optarg);
            o->tracking.max_age_us = ms * 1000u;
            break;
        }
        case O_HELP: case 'h': usage(stdout); exit(0);
        case O_VERSION: printf("%s %u.%u\n", prog, PLIM_FW_MAJOR, PLIM_FW_MINOR); exit(0);
        default: usage(stderr); return 2;
        }
    }
    if (o->track && o->npatterns > 0u)
        return fail_usage("%s", "--track reads the tape, not markers");
    if (o->frames) {
        if (optind >= argc)
            return fail_usage("%s", "--frame needs at least one FRAME.pgm");
        if (o->npatterns > 0u)
            return fail_usage("%s", "--frame reads the tape, not markers");
        o->first_frame = optind;
    } else if (optind + 1 < argc) {
        return fail_usage("one input file at most (got '%s' too)", argv[optind + 1]);
    }
    o->file = optind < argc ? argv[optind] : "-";
    if (o->tape && (o->have_degree || o->have_id || o->have_poly))
        return fail_usage("%s", "--tape replaces --degree/--id/--poly");
    if (o->have_id && o->have_poly)
        return fail_usage("%s", "give --id or --poly, not both");
    if (o->have_poly && !o->have_degree) {
        /* the word's top bit is x^M */
        uint32_t m = 0;
        while ((o->poly >> (m + 1u)) != 0u)
            m++;
        if (m < PLIM_SEQ_MIN_DEGREE || m > PLIM_SEQ_MAX_DEGREE)
            return fail_usage("%s", "--poly must be a word of degree 7..24 (its top bit is x^M)");
        o->degree = m;
    }
    if (o->tape && !read_manifest(o, o->tape))
        return 2;
    return 0;
}

/* --frame: one JSON object per frame, through the device layer (the
 * reading moved to the foot of the perpendicular from the frame centre,
 * docs/conventions.md section 3); frames 1e6/rate us apart. */
static int run_frames(const options_t *o, int argc, char **argv, plim_measure_t *m,
                      uint32_t pitch_um)
{
    int status = 0;
    for (int a = o->first_frame; a < argc; a++) {
        const char *why = "";
        uint32_t w = 0, h = 0, bpp = 1;
        void *img = plim_io_read_pgm(argv[a], &w, &h, &bpp, &why);
        const uint64_t t_us = (uint64_t)((double)(a - o->first_frame) * 1e6 / o->rate_hz + 0.5);
        plim_reading_t r;
        int err = PLIM_E_NULL;
        void *work = NULL;
        if (img) {
            const size_t need = plim_measure_work_bytes(w, w, h);
            work = w >= PLIM_DET_MIN_SAMPLES && w <= PLIM_DET_MAX_SAMPLES ? malloc(need) : NULL;
            if (work)
                plim_measure_set_work(m, work, need);
            err = plim_measure_frame(m, img, bpp, w, h, (size_t)w * bpp, t_us, &r);
            if (err == PLIM_E_LENGTH)
                why = "frame width must be 128..4096 and height at least 8";
            else if (err != PLIM_OK && err != PLIM_E_FLAT && err != PLIM_E_SATURATED)
                why = plim_strerror(err);
        }
        free(img);
        if (!img || (err != PLIM_OK && err != PLIM_E_FLAT && err != PLIM_E_SATURATED)) {
            fprintf(stderr, "%s: %s: %s\n", prog, argv[a], why);
            printf("{\"frame\": \"%s\", \"valid\": false, \"status\": \"bad_input\", "
                   "\"position_um\": null, \"bit_index\": null, \"ppb\": null, \"direction\": null, "
                   "\"quality\": 0, \"bits\": 0, \"errors\": 0, \"lateral_px\": null, "
                   "\"angle_deg\": null, \"tracking\": false, \"jump\": false, \"sigma_um\": null}\n",
                   argv[a]);
            status = 1;
            free(work);
            continue;
        }
        printf("{\"frame\": \"%s\", ", argv[a]);
        print_fields(&r, pitch_um);
        if (err == PLIM_E_FLAT)
            printf(", \"lateral_px\": null, \"angle_deg\": null, \"band_rows\": 0}\n");
        else
            printf(", \"lateral_px\": %.3f, \"angle_deg\": %.4f, \"band_rows\": %u}\n",
                   r.lateral_q16 / 65536.0, r.angle_mdeg / 1000.0, r.band_rows);
        fflush(stdout);
        free(work);
    }
    return status;
}

int main(int argc, char **argv)
{
    static options_t o;
    o.degree = PLIM_SEQ_DEFAULT_DEGREE;
    o.pitch_um = 1000;
    o.rate_hz = 100.0;
    plim_track_config_default(&o.tracking);
    int rc = parse_options(argc, argv, &o);
    if (rc != 0)
        return rc;

    static plim_seq_t seq;
    const int markers = o.npatterns > 0u;
    if (!markers) {
        int err;
        if (o.have_poly)
            err = plim_seq_init(&seq, o.degree, o.poly);
        else
            err = plim_seq_init_id(&seq, o.degree, o.have_id ? o.id : 0u);
        if (err != PLIM_OK) {
            fprintf(stderr, "%s: family %u %s: %s\n", prog, o.degree,
                    o.have_poly ? "polynomial" : "ID", plim_strerror(err));
            if (err == PLIM_E_ID)
                fprintf(stderr, "%s: IDs of family %u are 0..%u\n", prog, o.degree,
                        plim_seq_family_size(o.degree) - 1u);
            usage(stderr);
            return 2;
        }
    }
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq);
    cfg.pitch_um = o.pitch_um;
    if (o.set_min_bits) cfg.min_bits = o.min_bits;
    if (o.set_false) cfg.max_false_log2_q16 = o.max_false_log2_q16;
    if (o.set_resid) cfg.max_resid_q16 = o.max_resid_q16;
    if (o.set_margin) cfg.min_margin = o.min_margin;
    if (o.set_fit) cfg.fit_degree = o.fit_degree;
    plim_marker_config_t mcfg = {o.patterns, o.npatterns, o.len_check};
    /* one measurement context for the whole input: with --track, the
     * track runs through it; without, every frame is a cold start */
    static plim_measure_t m;
    static uint64_t work[(PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) + 7u) / 8u];
    o.tracking.on = (uint8_t)o.track;
    if (!markers) {
        const int err = plim_measure_init(&m, &cfg, &o.tracking, work, sizeof work);
        if (err != PLIM_OK) {
            fprintf(stderr, "%s: the detector limits are not valid together: %s\n", prog,
                    plim_strerror(err));
            usage(stderr);
            return 2;
        }
    }
    if (o.frames)
        return run_frames(&o, argc, argv, &m, cfg.pitch_um);

    FILE *in = stdin;
    if (strcmp(o.file, "-") != 0) {
        in = fopen(o.file, "r");
        if (!in) {
            fprintf(stderr, "%s: %s: %s\n", prog, o.file, strerror(errno));
            return 2;
        }
    }
    static uint16_t profile[PLIM_DET_MAX_SAMPLES];
    static plim_marker_t found[MAX_MARKERS];
    char *line = NULL;
    size_t cap = 0;
    long lineno = 0, frame = 0;
    int status = 0;
    uint64_t t_prev = 0;
    int have_t = 0;
    const double period_us = 1e6 / o.rate_hz;
    ssize_t got;
    while ((got = getline(&line, &cap, in)) != -1) {
        lineno++;
        const long ctl = plim_io_control_byte(line, (size_t)got);
        if (ctl < 0 && plim_io_skip_line(line))
            continue;
        size_t bad = 0;
        const char *why = "";
        char *samples = line;
        uint64_t t_us = 0;
        const int tt = ctl >= 0 ? 0 : plim_io_time_token(line, &t_us, &samples);
        if (tt == 0) /* no time: a frame period after the last one */
            t_us = have_t ? t_prev + (uint64_t)(period_us + 0.5) : 0u;
        long n;
        if (ctl >= 0) {
            n = -2;
            fprintf(stderr, "%s: %s: line %ld: byte %ld is a control character (0x%02x)\n", prog,
                    o.file, lineno, ctl + 1, (unsigned char)line[ctl]);
        } else if (tt < 0 || (tt > 0 && have_t && t_us < t_prev)) {
            n = -3;
            fprintf(stderr, "%s: %s: line %ld: %s\n", prog, o.file, lineno,
                    tt < 0 ? "t= must be a whole number of microseconds, then a space"
                           : "t= goes back in time (the times must not decrease)");
        } else {
            n = plim_io_parse_profile(samples, profile, PLIM_DET_MAX_SAMPLES, &bad, &why);
            if (n < 0)
                fprintf(stderr, "%s: %s: line %ld: sample %zu %s\n", prog, o.file, lineno, bad,
                        why);
            else if (n < (long)PLIM_DET_MIN_SAMPLES)
                fprintf(stderr, "%s: %s: line %ld: %ld samples; a profile has 128..4096\n", prog,
                        o.file, lineno, n);
        }
        if (n < (long)PLIM_DET_MIN_SAMPLES) {
            status = 1;
            if (!markers)
                print_null_reading(lineno, "bad_input");
            continue;
        }
        frame++;
        t_prev = t_us;
        have_t = 1;
        if (markers) {
            uint32_t count = 0;
            int err = plim_det_markers(&mcfg, profile, (uint32_t)n, work, sizeof work, found,
                                       MAX_MARKERS, &count);
            if (err != PLIM_OK && err != PLIM_E_FLAT && err != PLIM_E_SATURATED) {
                fprintf(stderr, "%s: line %ld: %s\n", prog, lineno, plim_strerror(err));
                status = 1;
            }
            print_markers(lineno, found, count);
        } else {
            plim_reading_t r;
            int err = plim_measure_profile(&m, profile, (uint32_t)n, t_us, &r);
            if (err != PLIM_OK && err != PLIM_E_FLAT && err != PLIM_E_SATURATED) {
                fprintf(stderr, "%s: line %ld: %s\n", prog, lineno, plim_strerror(err));
                status = 1;
            }
            r.seq = (uint64_t)(frame - 1);
            print_reading(lineno, &r, cfg.pitch_um);
        }
        fflush(stdout);
    }
    free(line);
    if (in != stdin)
        fclose(in);
    return status;
}
