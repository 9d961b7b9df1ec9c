/*
 * seq_tables.h - the generated tables of the sequence library (private).
 *
 * Written at build time by tools/gen_seq_tables.py into build/gen/:
 * plim_seq_polys.c (the primitive polynomials per family) and
 * plim_seq16_table.c (the default-tape window table, plim/seq.h).
 */
#ifndef PLIM_SEQ_TABLES_H
#define PLIM_SEQ_TABLES_H

#include <stdint.h>

#include "plim/seq.h"

typedef struct plim_seq_family_table {
    uint32_t family_size;  /* all primitive polynomials of this degree */
    uint32_t shipped;      /* how many, from ID 0, are shipped */
    uint32_t poly0;        /* the polynomial of ID 0 when low is NULL */
    const uint16_t *low;   /* families shipped in full (M <= 16), ascending:
                            * polynomial id is x^M | low[id] (2 bytes each) */
} plim_seq_family_table_t;

/* Indexed by degree - PLIM_SEQ_MIN_DEGREE. */
extern const plim_seq_family_table_t
    plim_seq_family_tables[PLIM_SEQ_MAX_DEGREE - PLIM_SEQ_MIN_DEGREE + 1u];

#endif /* PLIM_SEQ_TABLES_H */
