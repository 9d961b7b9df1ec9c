/*
 * fuzz_registers.h - the register invariant that fuzz_modbus and
 * fuzz_config both check: whatever the input did, every readable
 * configuration register holds a value its table allows (one of its values,
 * or within min..max), and tape_degree and tape_id name a tape the firmware
 * holds. Decoded here from the words, independently of sensor.c.
 * Needs fuzz_common.h, plim_registers.h and plim/seq.h before it.
 */
#ifndef PLIM_FUZZ_REGISTERS_H
#define PLIM_FUZZ_REGISTERS_H

/* The value of register ri from its words w (high word first). */
static inline int64_t fuzz_reg_value(const plim_reg_info_t *ri, const uint16_t *w)
{
    uint64_t u = 0;
    for (unsigned i = 0; i < ri->words; i++)
        u = (u << 16) | w[i];
    const unsigned bits = 16u * ri->words;
    if (ri->is_signed && bits < 64u && ((u >> (bits - 1u)) & 1u))
        return (int64_t)u - (int64_t)(1ull << bits);
    return (int64_t)u;
}

/* The invariant over a sensor's configuration registers cfg (indexed by
 * register address). */
static inline void fuzz_check_registers(const uint16_t *cfg)
{
    int64_t degree = -1, id = -1;
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        if (!ri->readable)
            continue;
        const int64_t v = fuzz_reg_value(ri, &cfg[ri->addr]);
        if (ri->values) {
            int found = 0;
            for (unsigned k = 0; k < ri->n_values; k++)
                found |= ri->values[k] == v;
            if (!found)
                fprintf(stderr, "register %s = %lld: not an allowed value\n", ri->name,
                        (long long)v);
            FUZZ_CHECK(found);
        } else {
            if (v < ri->min || v > ri->max)
                fprintf(stderr, "register %s = %lld: outside %lld..%lld\n", ri->name,
                        (long long)v, (long long)ri->min, (long long)ri->max);
            FUZZ_CHECK(v >= ri->min && v <= ri->max);
        }
        if (ri->addr == PLIM_REG_TAPE_DEGREE)
            degree = v;
        if (ri->addr == PLIM_REG_TAPE_ID)
            id = v;
    }
    uint32_t poly;
    FUZZ_CHECK(plim_seq_poly((unsigned)degree, (uint32_t)id, &poly) == PLIM_OK);
}

#endif /* PLIM_FUZZ_REGISTERS_H */
