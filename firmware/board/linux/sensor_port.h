/*
 * sensor_port.h - the Linux board's port of the register contract
 * (plim_sensor_port_t, firmware/device/sensor.h): a pthread mutex,
 * CLOCK_MONOTONIC, the POSIX configuration store.
 */
#ifndef PLIM_BOARD_SENSOR_PORT_H
#define PLIM_BOARD_SENSOR_PORT_H

#include "sensor.h"

/* One mutex for every sensor of the process (a process has one; the
 * tests make many, one after the other). */
extern const plim_sensor_port_t plim_sensor_posix;

#endif /* PLIM_BOARD_SENSOR_PORT_H */
