/*
 * seq_tables.h - the generated tables of the sequence library (private).
 *
 * Written at build time by tools/gen_seq_tables.py into build/gen/:
 * plim_seq_polys.c (the family sizes, and family 16's polynomial at every
 * PLIM_SEQ16_MARK_EVERY-th ID, where plim_seq_poly()'s search starts) and
 * plim_seq16_table.c (the default-tape window table, plim/seq.h).
 */
#ifndef PLIM_SEQ_TABLES_H
#define PLIM_SEQ_TABLES_H

#include <stdint.h>

#include "plim/seq.h"

typedef struct plim_seq_family_table {
    uint32_t family_size;  /* all primitive polynomials of this degree */
    uint32_t shipped;      /* how many, from ID 0, the firmware holds */
} plim_seq_family_table_t;

/* Indexed by degree - PLIM_SEQ_MIN_DEGREE. */
extern const plim_seq_family_table_t
    plim_seq_family_tables[PLIM_SEQ_MAX_DEGREE - PLIM_SEQ_MIN_DEGREE + 1u];

/* Family 16: the polynomial of ID k * PLIM_SEQ16_MARK_EVERY is
 * x^16 | plim_seq16_marks[k]. */
#define PLIM_SEQ16_MARK_EVERY 64u
extern const uint16_t plim_seq16_marks[2048u / PLIM_SEQ16_MARK_EVERY];

#endif /* PLIM_SEQ_TABLES_H */
