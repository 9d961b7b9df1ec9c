/* error.c - descriptions of the core's error codes (plim/error.h). */
#include "plim/error.h"

const char *plim_strerror(int err)
{
    switch (err) {
    case PLIM_OK: return "success";
    case PLIM_E_NULL: return "a required pointer was NULL";
    case PLIM_E_DEGREE: return "degree outside 7..24";
    case PLIM_E_ID: return "ID outside the family";
    case PLIM_E_NOT_SHIPPED: return "ID not in the firmware tables (give the polynomial)";
    case PLIM_E_POLY: return "not a primitive polynomial of that degree";
    case PLIM_E_INDEX: return "bit index outside the period";
    case PLIM_E_COUNT: return "count outside its range or larger than its buffer";
    case PLIM_E_WINDOW: return "window not in any m-sequence";
    case PLIM_E_INTERNAL: return "internal error";
    case PLIM_E_LENGTH: return "profile length outside 128..4096 samples";
    case PLIM_E_WORKSPACE: return "workspace too small";
    case PLIM_E_CONFIG: return "configuration value out of range";
    case PLIM_E_FLAT: return "constant profile";
    case PLIM_E_SATURATED: return "profile saturated";
    default: return "unknown error";
    }
}
