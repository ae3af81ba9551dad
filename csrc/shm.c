/* shm.c -- the exclusive creation of a private shared-memory object
 * (shm.h); setup only. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "furuta.h"
#include "shm.h"

int fr_shm_create(const char *name, mode_t mode, size_t size, void **map)
{
    int fd = shm_open(name, O_RDWR | O_CREAT | O_EXCL, 0600);
    if (fd < 0 && errno == EEXIST) {
        if (shm_unlink(name) != 0) {
            errno = EEXIST;
            return FR_ESYS;
        }
        fd = shm_open(name, O_RDWR | O_CREAT | O_EXCL, 0600);
    }
    if (fd < 0)
        return FR_ESYS;
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || st.st_uid != geteuid() ||
        fchmod(fd, mode) != 0 || ftruncate(fd, (off_t)size) != 0) {
        int e = errno;
        close(fd);
        shm_unlink(name);
        errno = e ? e : EPERM;
        return FR_ESYS;
    }
    void *m = mmap(NULL, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    close(fd);
    if (m == MAP_FAILED) {
        int e = errno;
        shm_unlink(name);
        errno = e;
        return FR_ESYS;
    }
    *map = m;
    return FR_OK;
}
