/*
 * plim/error.h - the one error enum of the PLIM core.
 *
 * 0 is success; every error is negative. Functions that return a count or a
 * bit return it as a non-negative int and errors as these codes.
 */
#ifndef PLIM_ERROR_H
#define PLIM_ERROR_H

#ifdef __cplusplus
extern "C" {
#endif

typedef enum plim_err {
    PLIM_OK = 0,
    PLIM_E_NULL = -1,        /* a required pointer argument was NULL */
    PLIM_E_DEGREE = -2,      /* degree outside PLIM_SEQ_MIN_DEGREE..PLIM_SEQ_MAX_DEGREE */
    PLIM_E_ID = -3,          /* ID outside the family (0..family size - 1) */
    PLIM_E_NOT_SHIPPED = -4, /* a valid ID whose polynomial the firmware tables do not hold */
    PLIM_E_POLY = -5,        /* not a primitive polynomial of the stated degree */
    PLIM_E_INDEX = -6,       /* bit index outside 0..period - 1 */
    PLIM_E_COUNT = -7,       /* a count larger than its buffer or its allowed range */
    PLIM_E_WINDOW = -8,      /* a window that no m-sequence contains (all zero, or too wide) */
    PLIM_E_INTERNAL = -9,    /* a broken invariant: a bug, never an input error */
    PLIM_E_LENGTH = -10,     /* profile length outside PLIM_DET_MIN/MAX_SAMPLES */
    PLIM_E_WORKSPACE = -11,  /* workspace smaller than plim_det_work_bytes() */
    PLIM_E_CONFIG = -12,     /* a configuration field out of its documented range */
    PLIM_E_FLAT = -13,       /* constant profile: nothing to read */
    PLIM_E_SATURATED = -14   /* a tenth or more of the samples clipped at full scale */
} plim_err_t;

/* A short, static, English description of an error code ("unknown error"
 * for values outside the enum). */
const char *plim_strerror(int err);

#ifdef __cplusplus
}
#endif

#endif /* PLIM_ERROR_H */
