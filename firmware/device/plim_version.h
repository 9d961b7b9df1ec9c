/*
 * plim_version.h - the firmware version, MAJOR.MINOR:
 * plim-sensor reports it (register firmware_version, device identification,
 * report server ID) and plim-detect --version prints it.
 */
#ifndef PLIM_DEVICE_VERSION_H
#define PLIM_DEVICE_VERSION_H

#define PLIM_FW_MAJOR 0u
#define PLIM_FW_MINOR 1u

#endif
