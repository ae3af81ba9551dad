/* shm.h -- setup only (never from the tick): the exclusive creation of a
 * private shared-memory object, for the log ring (ring.c) and the action
 * slot (action.c).
 *
 * fr_shm_create makes /dev/shm/<name> exclusively (O_EXCL: nobody else may
 * have made it), 0600 until it is the caller's, owned by the effective user,
 * then fchmod to `mode` and ftruncate to `size`, and maps it read-write.  One
 * left behind by a run that died is unlinked first; in a sticky /dev/shm only
 * its owner (or root) can.  On any failure nothing is left behind (the name
 * is unlinked) and errno says why.  FR_OK or FR_ESYS. */
#ifndef FURUTA_SHM_H
#define FURUTA_SHM_H

#include <stddef.h>
#include <sys/types.h>

int fr_shm_create(const char *name, mode_t mode, size_t size, void **map);

#endif
