/*
 * sensor_port.c - the Linux board's port of the register contract (see
 * sensor_port.h).
 */
#include <pthread.h>

#include "sensor_port.h"
#include "source.h"

static pthread_mutex_t state_lock = PTHREAD_MUTEX_INITIALIZER;

static void posix_lock(void *arg)
{
    (void)arg;
    pthread_mutex_lock(&state_lock);
}

static void posix_unlock(void *arg)
{
    (void)arg;
    pthread_mutex_unlock(&state_lock);
}

static uint64_t posix_now(void *arg)
{
    (void)arg;
    return plim_now_ns();
}

const plim_sensor_port_t plim_sensor_posix = {posix_lock, posix_unlock, posix_now,
                                              &plim_store_posix, NULL};
