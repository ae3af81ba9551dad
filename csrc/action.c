/* action.c -- the action slot (action.h): a seqlock with one writer in
 * shared memory, read by FR_CTRL_EXTERNAL in the tick. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "action.h"
#include "loop_internal.h"
#include "shm.h"

#define LD(x) __atomic_load_n(&(x), __ATOMIC_RELAXED)
#define ST(x, v) __atomic_store_n(&(x), (v), __ATOMIC_RELAXED)

static void init(fr_action_slot *s, uint32_t mapped)
{
    memset(s, 0, sizeof *s);
    s->version = FR_ACTION_VERSION;
    s->mapped = mapped;
    __atomic_thread_fence(__ATOMIC_RELEASE);
    __atomic_store_n(&s->magic, FR_ACTION_MAGIC, __ATOMIC_RELEASE);
}

int fr_action_create(const char *shm_name, fr_action_slot **out)
{
    if (!(shm_name && *shm_name)) {
        fr_action_slot *s = calloc(1, sizeof *s);
        if (!s)
            return FR_ENOMEM;
        init(s, 0);
        *out = s;
        return FR_OK;
    }
    /* as the log ring (shm.h): exclusive, private, one left behind by a run
     * that died unlinked first; but 0600: writing it commands torque */
    void *m;
    if (fr_shm_create(shm_name, 0600, sizeof(fr_action_slot), &m) != FR_OK)
        return FR_ESYS;
    fr_action_slot *s = m;
    init(s, 1);
    *out = s;
    return FR_OK;
}

int fr_action_open(const char *shm_name, fr_action_slot **out, uint32_t *owner)
{
    int fd = shm_open(shm_name, O_RDWR, 0);
    if (fd < 0)
        return errno == ENOENT ? FR_ESTATE : FR_ESYS;
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || (st.st_mode & 077) ||
        (size_t)st.st_size < sizeof(fr_action_slot)) {
        close(fd);
        return FR_EINVAL;
    }
    fr_action_slot *s = mmap(NULL, sizeof *s, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    close(fd);
    if (s == MAP_FAILED)
        return FR_ESYS;
    if (__atomic_load_n(&s->magic, __ATOMIC_ACQUIRE) != FR_ACTION_MAGIC ||
        s->version != FR_ACTION_VERSION || s->mapped != 1) {
        munmap(s, sizeof *s);
        return FR_EINVAL;
    }
    *owner = (uint32_t)st.st_uid;
    *out = s;
    return FR_OK;
}

void fr_action_close(fr_action_slot *s)
{
    if (!s)
        return;
    if (s->mapped)
        munmap(s, sizeof *s);
    else
        free(s);
}

int fr_action_unlink(const char *shm_name)
{
    return shm_unlink(shm_name) == 0 ? FR_OK : FR_ESYS;
}

int fr_action_claim(fr_action_slot *s, int32_t pid, int32_t expect, int32_t *holder)
{
    int32_t e = expect;
    if (pid > 0 && __atomic_compare_exchange_n(&s->writer_pid, &e, pid, 0, __ATOMIC_ACQ_REL,
                                               __ATOMIC_ACQUIRE))
        return FR_OK;
    *holder = pid > 0 ? e : 0;
    return pid > 0 && e == pid ? FR_OK : FR_ESTATE;
}

void fr_action_release(fr_action_slot *s, int32_t pid)
{
    int32_t e = pid;
    __atomic_compare_exchange_n(&s->writer_pid, &e, 0, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE);
}

uint64_t fr_action_write(fr_action_slot *s, double tau_nm, int64_t t_ns)
{
    uint32_t q = LD(s->seq);
    uint64_t n = LD(s->count) + 1, bits;
    memcpy(&bits, &tau_nm, sizeof bits);
    ST(s->seq, q + 1); /* odd: a write in progress */
    __atomic_thread_fence(__ATOMIC_RELEASE);
    ST(s->tau_bits, bits);
    ST(s->t_ns, t_ns);
    ST(s->count, n);
    __atomic_store_n(&s->seq, q + 2, __ATOMIC_RELEASE);
    return n;
}

int fr_action_read(const fr_action_slot *s, double *tau_nm, uint64_t *count, int64_t *t_ns)
{
    for (int attempt = 0; attempt < 4; attempt++) {
        uint32_t s0 = __atomic_load_n(&s->seq, __ATOMIC_ACQUIRE);
        if (s0 & 1u)
            continue;
        uint64_t bits = LD(s->tau_bits), n = LD(s->count);
        int64_t t = LD(s->t_ns);
        __atomic_thread_fence(__ATOMIC_ACQUIRE);
        if (LD(s->seq) != s0)
            continue;
        memcpy(tau_nm, &bits, sizeof bits);
        *count = n;
        *t_ns = t;
        return FR_OK;
    }
    return FR_EAGAIN;
}

void fr_action_ack(fr_action_slot *s, uint64_t count)
{
    __atomic_store_n(&s->ack_count, count, __ATOMIC_RELEASE);
}

uint64_t fr_action_acked(const fr_action_slot *s)
{
    return __atomic_load_n(&s->ack_count, __ATOMIC_ACQUIRE);
}

/* atomic: the daemon attaches the slot to a loop whose RT thread runs (its
 * kind reads the pointer each tick); a slot is never freed while attached */
void fr_loop_attach_action(fr_loop *L, fr_action_slot *s)
{
    __atomic_store_n(&L->cs.ext.slot, s, __ATOMIC_RELEASE);
}
