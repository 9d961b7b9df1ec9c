/*
 * seq.c - PLIM sequences: jump-ahead generation and window lookup.
 *
 * Field arithmetic is in GF(2)[x]/q(x), q the reciprocal of the generating
 * polynomial (the characteristic polynomial of the recurrence). Elements are
 * uint32_t words of M bits (bit i = coefficient of x^i). s[k] is the constant
 * coefficient of x^k mod q; the window at k is W(x^k mod q) for a fixed linear
 * bijection W (a Hankel matrix of s[0..2M-2]); so a window's index is
 * log_x of W^-1(window). See docs/sequences.md.
 */
#include "plim/seq.h"

#include "seq_tables.h"
#include "plim_bits.h"

/* a*b mod q, deg q = m, a and b < 2^m. At most m iterations. */
static uint32_t gf_mul(uint32_t a, uint32_t b, uint32_t q, uint32_t m)
{
    const uint32_t top = 1u << m;
    uint32_t r = 0;
    while (b != 0u) {
        if (b & 1u)
            r ^= a;
        b >>= 1;
        a <<= 1;
        if (a & top)
            a ^= q;
    }
    return r;
}

/* a^e mod q by square and multiply: at most 2*32 multiplications. */
static uint32_t gf_pow(uint32_t a, uint32_t e, uint32_t q, uint32_t m)
{
    uint32_t r = 1;
    while (e != 0u) {
        if (e & 1u)
            r = gf_mul(r, a, q, m);
        a = gf_mul(a, a, q, m);
        e >>= 1;
    }
    return r;
}

/* Prime factorisation of n < 2^24 by trial division (at most 2048 steps).
 * Returns the number of distinct primes, or 0 when more than `max`. */
static uint32_t factorize(uint32_t n, uint32_t *primes, uint32_t *exps,
                          uint32_t max)
{
    uint32_t count = 0;
    for (uint32_t d = 2; d * d <= n; d += (d == 2u) ? 1u : 2u) {
        if (n % d != 0u)
            continue;
        if (count == max)
            return 0;
        primes[count] = d;
        exps[count] = 0;
        while (n % d == 0u) {
            n /= d;
            exps[count]++;
        }
        count++;
    }
    if (n > 1u) {
        if (count == max)
            return 0;
        primes[count] = n;
        exps[count] = 1;
        count++;
    }
    return count;
}

static int degree_ok(unsigned degree)
{
    return degree >= PLIM_SEQ_MIN_DEGREE && degree <= PLIM_SEQ_MAX_DEGREE;
}

size_t plim_seq_sizeof(void)
{
    return sizeof(plim_seq_t);
}

uint32_t plim_seq_family_size(unsigned degree)
{
    if (!degree_ok(degree))
        return 0;
    return plim_seq_family_tables[degree - PLIM_SEQ_MIN_DEGREE].family_size;
}

uint32_t plim_seq_shipped_ids(unsigned degree)
{
    if (!degree_ok(degree))
        return 0;
    return plim_seq_family_tables[degree - PLIM_SEQ_MIN_DEGREE].shipped;
}

int plim_seq_check_id(unsigned degree, uint32_t id)
{
    if (!degree_ok(degree))
        return PLIM_E_DEGREE;
    const plim_seq_family_table_t *f =
        &plim_seq_family_tables[degree - PLIM_SEQ_MIN_DEGREE];
    if (id >= f->family_size)
        return PLIM_E_ID;
    if (id >= f->shipped)
        return PLIM_E_NOT_SHIPPED;
    return PLIM_OK;
}

/* 1 when poly (degree m: bit m and bit 0 set) is primitive: x has order
 * n = 2^m - 1 modulo its reciprocal q; primes: the np primes dividing n. */
static int full_order(uint32_t poly, uint32_t m, const uint32_t *primes, uint32_t np)
{
    const uint32_t n = (1u << m) - 1u;
    const uint32_t q = plim_reverse_bits(poly, m + 1u);
    /* x^n = 1, i.e. x^(2^m) = x (x is invertible: q(0) = 1): m squarings */
    uint32_t r = 2u;
    for (uint32_t i = 0; i < m; i++)
        r = gf_mul(r, r, q, m);
    if (r != 2u)
        return 0;
    for (uint32_t i = 0; i < np; i++)
        if (gf_pow(2u, n / primes[i], q, m) == 1u)
            return 0;
    return 1;
}

int plim_seq_poly(unsigned degree, uint32_t id, uint32_t *poly)
{
    if (poly == NULL)
        return PLIM_E_NULL;
    const int err = plim_seq_check_id(degree, id);
    if (err != PLIM_OK)
        return err;
    uint32_t primes[PLIM_SEQ_MAX_FACTORS], exps[PLIM_SEQ_MAX_FACTORS];
    const uint32_t np = factorize((1u << degree) - 1u, primes, exps, PLIM_SEQ_MAX_FACTORS);
    if (np == 0u)
        return PLIM_E_INTERNAL;
    /* the id-th primitive polynomial in ascending order: from the mark at
     * or below id (family 16), else from x^M + 1, the primitive ones among
     * the candidates that follow counted off; a candidate of an even number
     * of terms has the factor x + 1 and is skipped untested */
    uint32_t p = (1u << degree) | 1u, left = id;
    if (degree == 16u) {
        p = (1u << 16) | plim_seq16_marks[id / PLIM_SEQ16_MARK_EVERY];
        left = id % PLIM_SEQ16_MARK_EVERY;
    }
    for (;; p += 2u) {
        if (p >> (degree + 1u))
            return PLIM_E_INTERNAL; /* fewer than the table says: impossible */
        if (plim_parity32(p) && full_order(p, degree, primes, np)) {
            if (left == 0u)
                break;
            left--;
        }
    }
    *poly = p;
    return PLIM_OK;
}

int plim_seq_is_primitive(unsigned degree, uint32_t poly)
{
    if (!degree_ok(degree))
        return PLIM_E_DEGREE;
    if ((poly >> degree) != 1u || (poly & 1u) == 0u)
        return 0;
    uint32_t primes[PLIM_SEQ_MAX_FACTORS], exps[PLIM_SEQ_MAX_FACTORS];
    uint32_t np = factorize((1u << degree) - 1u, primes, exps, PLIM_SEQ_MAX_FACTORS);
    if (np == 0u)
        return PLIM_E_INTERNAL;
    /* x has order n modulo q exactly when q (and so poly) is primitive. */
    return full_order(poly, degree, primes, np);
}

/* Window of field element r: bit i = L(r x^i) = parity(r & s[i..i+M-1]). */
static uint32_t state_of(const plim_seq_t *s, uint32_t r)
{
    uint32_t w = 0;
    for (uint32_t i = 0; i < s->degree; i++)
        w |= plim_parity32(r & (uint32_t)(s->head >> i) & s->period) << i;
    return w;
}

uint32_t plim_seq_step(const plim_seq_t *s, uint32_t window)
{
    return (window >> 1) | (plim_parity32(window & s->taps) << (s->degree - 1u));
}

uint32_t plim_seq_step_back(const plim_seq_t *s, uint32_t window)
{
    /* s[k] = s[k+M] ^ XOR_{j=1..M-1} a_j s[k+j], since a_0 = 1 */
    const uint32_t top = 1u << (s->degree - 1u);
    uint32_t old = plim_parity32(window & ((s->taps >> 1) | top));
    return ((window << 1) & s->period) | old;
}

uint32_t plim_seq_reverse(const plim_seq_t *s, uint32_t window)
{
    return plim_reverse_bits(window, s->degree);
}

/* Invert the Hankel map W over GF(2): s->inv[c] is row c of W^-1. */
static int invert_window_map(plim_seq_t *s)
{
    const uint32_t m = s->degree;
    uint32_t a[PLIM_SEQ_MAX_DEGREE], b[PLIM_SEQ_MAX_DEGREE];
    for (uint32_t i = 0; i < m; i++) {
        /* row i, column j: bit i of the window of x^j, i.e. s[i+j] */
        a[i] = (uint32_t)(s->head >> i) & s->period;
        b[i] = 1u << i;
    }
    for (uint32_t c = 0; c < m; c++) {
        uint32_t piv = c;
        while (piv < m && !((a[piv] >> c) & 1u))
            piv++;
        if (piv == m)
            return PLIM_E_INTERNAL; /* singular: impossible for an m-sequence */
        uint32_t t = a[c]; a[c] = a[piv]; a[piv] = t;
        t = b[c]; b[c] = b[piv]; b[piv] = t;
        for (uint32_t i = 0; i < m; i++) {
            if (i != c && ((a[i] >> c) & 1u)) {
                a[i] ^= a[c];
                b[i] ^= b[c];
            }
        }
    }
    for (uint32_t c = 0; c < m; c++)
        s->inv[c] = b[c];
    return PLIM_OK;
}

/* x^-1 mod m for gcd(x, m) = 1, m < 2^24 (extended Euclid in int64_t). */
static uint32_t mod_inverse(uint32_t x, uint32_t m)
{
    int64_t r0 = (int64_t)m, r1 = (int64_t)(x % m), t0 = 0, t1 = 1;
    while (r1 != 0) {
        int64_t qt = r0 / r1, tmp = r0 - qt * r1;
        r0 = r1; r1 = tmp;
        tmp = t0 - qt * t1;
        t0 = t1; t1 = tmp;
    }
    if (t0 < 0)
        t0 += (int64_t)m;
    return (uint32_t)t0;
}

/* Baby steps gamma^j, j < step, into bs_val/bs_idx[off..], sorted by value
 * (insertion sort: at most 725 entries, once per init). */
static void build_baby_steps(plim_seq_t *s, const plim_seq_factor_t *f)
{
    uint32_t *val = &s->bs_val[f->off];
    uint16_t *idx = &s->bs_idx[f->off];
    uint32_t g = 1;
    for (uint32_t j = 0; j < f->step; j++) {
        uint32_t i = j;
        while (i > 0u && val[i - 1u] > g) {
            val[i] = val[i - 1u];
            idx[i] = idx[i - 1u];
            i--;
        }
        val[i] = g;
        idx[i] = (uint16_t)j;
        g = gf_mul(g, f->gamma, s->recip, s->degree);
    }
}

int plim_seq_init(plim_seq_t *s, unsigned degree, uint32_t poly)
{
    if (s == NULL)
        return PLIM_E_NULL;
    int prim = plim_seq_is_primitive(degree, poly);
    if (prim < 0)
        return prim;
    if (prim == 0)
        return PLIM_E_POLY;

    const uint32_t m = degree;
    s->degree = m;
    s->poly = poly;
    s->period = (1u << m) - 1u;
    s->recip = plim_reverse_bits(poly, m + 1u);
    s->taps = s->recip & s->period;
    s->table = (m == PLIM_SEQ_DEFAULT_DEGREE && poly == PLIM_SEQ_DEFAULT_POLY)
                   ? plim_seq16_table
                   : NULL;

    uint32_t w = 1u; /* window at 0: s[0] = 1, s[1..M-1] = 0 */
    s->head = 0;
    for (uint32_t t = 0; t < 2u * m - 1u; t++) {
        s->head |= (uint64_t)(w & 1u) << t;
        w = plim_seq_step(s, w);
    }
    int err = invert_window_map(s);
    if (err != PLIM_OK)
        return err;

    uint32_t primes[PLIM_SEQ_MAX_FACTORS], exps[PLIM_SEQ_MAX_FACTORS];
    const uint32_t n = s->period;
    s->nfactors = factorize(n, primes, exps, PLIM_SEQ_MAX_FACTORS);
    if (s->nfactors == 0u)
        return PLIM_E_INTERNAL;
    uint32_t off = 0;
    for (uint32_t i = 0; i < s->nfactors; i++) {
        plim_seq_factor_t *f = &s->factor[i];
        f->p = primes[i];
        f->e = exps[i];
        f->pe = 1;
        for (uint32_t j = 0; j < f->e; j++)
            f->pe *= f->p;
        f->cofactor = n / f->pe;
        f->crt = (uint32_t)(((uint64_t)f->cofactor *
                             mod_inverse(f->cofactor % f->pe, f->pe)) % n);
        f->g = gf_pow(2u, f->cofactor, s->recip, m);
        f->gamma = gf_pow(f->g, f->pe / f->p, s->recip, m);
        uint32_t step = 1;
        while (step * step < f->p)
            step++;
        if (off + step > PLIM_SEQ_BSGS_MAX)
            return PLIM_E_INTERNAL;
        f->step = (uint16_t)step;
        f->off = (uint16_t)off;
        f->giant = gf_pow(f->gamma, f->p - step, s->recip, m);
        build_baby_steps(s, f);
        off += step;
    }
    return PLIM_OK;
}

int plim_seq_init_id(plim_seq_t *s, unsigned degree, uint32_t id)
{
    uint32_t poly;
    int err = plim_seq_poly(degree, id, &poly);
    if (err != PLIM_OK)
        return err;
    return plim_seq_init(s, degree, poly);
}

int plim_seq_bit(const plim_seq_t *s, uint32_t k)
{
    if (s == NULL)
        return PLIM_E_NULL;
    if (k >= s->period)
        return PLIM_E_INDEX;
    return (int)(gf_pow(2u, k, s->recip, s->degree) & 1u);
}

int plim_seq_state(const plim_seq_t *s, uint32_t k, uint32_t *window)
{
    if (s == NULL || window == NULL)
        return PLIM_E_NULL;
    if (k >= s->period)
        return PLIM_E_INDEX;
    *window = state_of(s, gf_pow(2u, k, s->recip, s->degree));
    return PLIM_OK;
}

int plim_seq_window(const plim_seq_t *s, uint32_t k, uint32_t n,
                    uint32_t *out, size_t out_words)
{
    if (s == NULL || out == NULL)
        return PLIM_E_NULL;
    if (k >= s->period)
        return PLIM_E_INDEX;
    if ((uint64_t)n > 32u * (uint64_t)out_words)
        return PLIM_E_COUNT;
    uint32_t w;
    (void)plim_seq_state(s, k, &w);
    uint32_t word = 0;
    for (uint32_t j = 0; j < n; j++) {
        word |= (w & 1u) << (j & 31u);
        if ((j & 31u) == 31u) {
            out[j >> 5] = word;
            word = 0;
        }
        w = plim_seq_step(s, w);
    }
    if ((n & 31u) != 0u)
        out[n >> 5] = word;
    return PLIM_OK;
}

/* Discrete log of t = gamma^d in the order-p subgroup: d in 0..p-1. */
static int dlog_prime(const plim_seq_t *s, const plim_seq_factor_t *f,
                      uint32_t t, uint32_t *d)
{
    const uint32_t *val = &s->bs_val[f->off];
    for (uint32_t i = 0; i <= f->step; i++) {
        uint32_t lo = 0, hi = f->step;
        while (lo < hi) {
            uint32_t mid = (lo + hi) >> 1;
            if (val[mid] < t)
                lo = mid + 1u;
            else
                hi = mid;
        }
        if (lo < f->step && val[lo] == t) {
            *d = (i * f->step + s->bs_idx[f->off + lo]) % f->p;
            return PLIM_OK;
        }
        t = gf_mul(t, f->giant, s->recip, s->degree);
    }
    return PLIM_E_INTERNAL;
}

/* Validate a window and turn it into its forward form; *shift is what to add
 * to the forward index for the caller's direction. */
static int forward_window(const plim_seq_t *s, uint32_t *window, plim_dir_t dir,
                          uint32_t *shift)
{
    if (*window == 0u || *window > s->period)
        return PLIM_E_WINDOW;
    *shift = 0;
    if (dir == PLIM_DIR_REVERSE) {
        *window = plim_reverse_bits(*window, s->degree);
        *shift = s->degree - 1u;
    }
    return PLIM_OK;
}

int plim_seq_locate_dlog(const plim_seq_t *s, uint32_t window, plim_dir_t dir,
                         uint32_t *k)
{
    if (s == NULL || k == NULL)
        return PLIM_E_NULL;
    uint32_t shift;
    int err = forward_window(s, &window, dir, &shift);
    if (err != PLIM_OK)
        return err;
    const uint32_t m = s->degree, q = s->recip, n = s->period;
    uint32_t r = 0;
    for (uint32_t c = 0; c < m; c++)
        r |= plim_parity32(s->inv[c] & window) << c;

    uint64_t acc = 0;
    for (uint32_t i = 0; i < s->nfactors; i++) {
        const plim_seq_factor_t *f = &s->factor[i];
        const uint32_t h = gf_pow(r, f->cofactor, q, m);
        uint32_t x = 0, pj = 1, rest = f->pe / f->p;
        for (uint32_t j = 0; j < f->e; j++) {
            /* t = (h * g^-x)^(p^(e-1-j)) lies in the order-p subgroup */
            uint32_t t = gf_mul(h, gf_pow(f->g, (f->pe - x) % f->pe, q, m), q, m);
            t = gf_pow(t, rest, q, m);
            uint32_t d;
            err = dlog_prime(s, f, t, &d);
            if (err != PLIM_OK)
                return err;
            x += d * pj;
            pj *= f->p;
            rest /= f->p;
        }
        acc = (acc + (uint64_t)x * f->crt) % n;
    }
    *k = (uint32_t)((acc + shift) % n);
    return PLIM_OK;
}

int plim_seq_locate(const plim_seq_t *s, uint32_t window, plim_dir_t dir,
                    uint32_t *k)
{
    if (s == NULL || k == NULL)
        return PLIM_E_NULL;
    if (s->table == NULL)
        return plim_seq_locate_dlog(s, window, dir, k);
    uint32_t shift;
    int err = forward_window(s, &window, dir, &shift);
    if (err != PLIM_OK)
        return err;
    *k = ((uint32_t)s->table[window] + shift) % s->period;
    return PLIM_OK;
}
