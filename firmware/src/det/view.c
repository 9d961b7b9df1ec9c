/*
 * view.c - the view behind a result, for plim_det_run_view() (detect.h):
 * copied out of the context and the workspace after the look whose result
 * is kept, before a later look reuses them.
 */
#include "det_internal.h"

void det_view_record(const det_ctx_t *c, int have_grid, plim_det_view_t *v)
{
    const uint32_t ne = c->ne < v->max_edges ? c->ne : v->max_edges;
    for (uint32_t j = 0; j < ne; j++) {
        v->edge_q16[j] = c->epos[j];
        v->edge_flags[j] = (uint8_t)(((c->eflag[j] & DET_EDGE_DROP) ? PLIM_DET_EDGE_DROPPED : 0u) |
                                     (c->eamp[j] > 0 ? PLIM_DET_EDGE_RISING : 0u));
    }
    v->edges = ne;
    v->cells = 0;
    v->decoded = 0;
    v->reverse = 0;
    v->k_first = 0;
    v->gfirst = 0;
    v->g_ref_q16 = 0;
    if (!have_grid || c->ncells == 0u || v->max_cells == 0u)
        return;
    const uint32_t L = c->ncells < v->max_cells ? c->ncells : v->max_cells;
    det_cursor_t k;
    det_cursor_init(c, &k);
    for (uint32_t j = 0; j <= L; j++)
        v->cell_q16[j] = det_cursor_u(c, &k, (c->gfirst + (int32_t)j) * Q16);
    uint32_t pred[(PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES) + 31u) / 32u];
    if (c->have_dec && c->cfg != NULL) {
        const det_decode_t d = {.reverse = c->dec_reverse, .k = c->dec_k, .has_w0 = 0u};
        det_predict(c->cfg->seq, &d, c->ncells, pred);
        v->decoded = 1;
        v->reverse = (uint8_t)c->dec_reverse;
        v->k_first = c->dec_k;
    }
    for (uint32_t j = 0; j < L; j++) {
        const uint32_t b = det_bit(c->bits, j), e = det_bit(c->erased, j);
        uint32_t f = (b ? PLIM_DET_CELL_BLACK : 0u) | (e ? PLIM_DET_CELL_ERASED : 0u);
        if (v->decoded) {
            const uint32_t p = det_bit(pred, j);
            f |= (p ? PLIM_DET_CELL_EXPECT : 0u) | (!e && p != b ? PLIM_DET_CELL_ERROR : 0u);
        }
        v->cell_flags[j] = (uint8_t)f;
    }
    v->cells = L;
    v->gfirst = c->gfirst;
    v->g_ref_q16 = det_fit_eval(&c->fit, 0, NULL);
}
