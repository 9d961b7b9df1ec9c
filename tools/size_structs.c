/* size_structs.c - the sizes of the structs a caller of the core and the
 * device layer allocates, as .bss symbols of that size: tools/size.sh reads
 * them back with nm from the Cortex-M7 build (make size). */
#include "measure.h"
#include "plim/detect.h"
#include "plim/seq.h"
#include "sensor.h"
char size_plim_seq_t[sizeof(plim_seq_t)];
char size_plim_det_config_t[sizeof(plim_det_config_t)];
char size_plim_det_result_t[sizeof(plim_det_result_t)];
char size_detector_workspace_N4096[PLIM_DET_WORK_BYTES(4096)];
char size_detector_workspace_N1024[PLIM_DET_WORK_BYTES(1024)];
/* the measurement context with its track (device layer, measure.h) */
char size_plim_measure_t[sizeof(plim_measure_t)];
char size_plim_reading_t[sizeof(plim_reading_t)];
/* the register contract's state (sensor.h) */
char size_plim_sensor_t[sizeof(plim_sensor_t)];
char size_plim_track_config_t[sizeof(plim_track_config_t)];
