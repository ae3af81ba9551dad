/* ring.c -- the SPSC log ring (see ring.h for the layout). */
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

#include "ring.h"
#include "shm.h"

_Static_assert(sizeof(fr_ring_hdr) == FR_RING_DATA_OFFSET,
               "ring header must fill the data offset exactly");

/* A slot can be rewritten by the producer while an observer copies it
 * (fr_ring_observe finds out afterwards, from write_count).  So that this is
 * no data race, the producer stores a record, and the observer loads it, as
 * relaxed atomic 8-byte words, ordered by the fences around write_count: the
 * seqlock argument of loop_internal.h's fr_pub_*_words, whose twin these
 * are.  On x86-64 and AArch64 they are plain loads and stores: no lock.  The
 * consumer needs none of this: read_count keeps the producer off its slots. */
typedef uint64_t ring_word __attribute__((__may_alias__));
_Static_assert(__atomic_always_lock_free(sizeof(ring_word), 0) &&
                   sizeof(fr_record) % sizeof(ring_word) == 0 &&
                   _Alignof(fr_record) >= _Alignof(ring_word) &&
                   FR_RING_DATA_OFFSET % sizeof(ring_word) == 0,
               "a record is copied in lock-free 8-byte words");

static void store_record(fr_record *slot, const fr_record *rec)
{
    ring_word *d = (ring_word *)slot;
    const ring_word *s = (const ring_word *)rec;
    for (size_t i = 0; i < sizeof *rec / sizeof *d; i++)
        __atomic_store_n(&d[i], s[i], __ATOMIC_RELAXED);
}

static void load_record(fr_record *out, const fr_record *slot)
{
    ring_word *d = (ring_word *)out;
    const ring_word *s = (const ring_word *)slot;
    for (size_t i = 0; i < sizeof *out / sizeof *d; i++)
        d[i] = __atomic_load_n(&s[i], __ATOMIC_RELAXED);
}

static size_t map_size(uint32_t capacity)
{
    return FR_RING_DATA_OFFSET + (size_t)capacity * sizeof(fr_record);
}

static int wrap(fr_ring_hdr *h, size_t size, int shared, fr_ring **out)
{
    fr_ring *r = calloc(1, sizeof *r);
    if (!r)
        return FR_ENOMEM;
    r->h = h;
    r->slots = (fr_record *)((char *)h + FR_RING_DATA_OFFSET);
    r->map_size = size;
    r->shared = shared;
    r->consumer = 1;
    *out = r;
    return FR_OK;
}

int fr_ring_create(const char *shm_name, uint32_t capacity, fr_ring **out)
{
    if (capacity < 2 || (capacity & (capacity - 1)))
        return FR_EINVAL;
    size_t size = map_size(capacity);
    fr_ring_hdr *h;
    int shared = shm_name && *shm_name;
    uint32_t owner = (uint32_t)geteuid();
    if (shared) {
        /* exclusively, private until fchmod: nobody else may have made it,
         * nobody else may write or truncate it (a truncated mapping is a
         * SIGBUS in the RT thread).  One left behind by a run that died is
         * unlinked first; in a sticky /dev/shm only its owner (or root) can. */
        void *m;
        if (fr_shm_create(shm_name, 0640, size, &m) != FR_OK)
            return FR_ESYS;
        h = m;
        memset(h, 0, size); /* prefault every page now, not on the RT path */
        h->writer_pid = (int32_t)getpid();
    } else {
        h = calloc(1, size);
        if (!h)
            return FR_ENOMEM;
    }
    h->version = FR_RING_VERSION;
    h->record_size = sizeof(fr_record);
    h->capacity = capacity;
    h->data_offset = FR_RING_DATA_OFFSET;
    atomic_store(&h->write_count, 0);
    atomic_store(&h->read_count, 0);
    atomic_store(&h->drop_count, 0);
    atomic_thread_fence(memory_order_release);
    h->magic = FR_RING_MAGIC; /* last: a reader sees a complete header */
    int rc = wrap(h, size, shared, out);
    if (rc == FR_OK)
        (*out)->owner_uid = owner;
    if (rc != FR_OK) {
        if (shared)
            munmap(h, size);
        else
            free(h);
    }
    return rc;
}

int fr_ring_open(const char *shm_name, int consumer, fr_ring **out)
{
    int fd = shm_open(shm_name, consumer ? O_RDWR : O_RDONLY, 0);
    if (fd < 0)
        return errno == ENOENT ? FR_ESTATE : FR_ESYS;
    struct stat st;
    /* a segment anyone but its owner may write is not the daemon's ring */
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || (st.st_mode & 022) ||
        (size_t)st.st_size < FR_RING_DATA_OFFSET) {
        close(fd);
        return FR_EINVAL;
    }
    size_t size = (size_t)st.st_size;
    int prot = consumer ? PROT_READ | PROT_WRITE : PROT_READ;
    fr_ring_hdr *h = mmap(NULL, size, prot, MAP_SHARED, fd, 0);
    close(fd);
    if (h == MAP_FAILED)
        return FR_ESYS;
    if (h->magic != FR_RING_MAGIC || h->version != FR_RING_VERSION ||
        h->record_size != sizeof(fr_record) ||
        map_size(h->capacity) > size) {
        munmap(h, size);
        return FR_EINVAL;
    }
    int rc = wrap(h, size, 1, out);
    if (rc != FR_OK) {
        munmap(h, size);
    } else {
        (*out)->consumer = consumer;
        (*out)->owner_uid = (uint32_t)st.st_uid;
    }
    return rc;
}

void fr_ring_close(fr_ring *r)
{
    if (!r)
        return;
    if (r->shared)
        munmap(r->h, r->map_size);
    else
        free(r->h);
    free(r);
}

int fr_ring_unlink(const char *shm_name)
{
    return shm_unlink(shm_name) == 0 ? FR_OK : FR_ESYS;
}

int fr_ring_push(fr_ring *r, const fr_record *rec)
{
    fr_ring_hdr *h = r->h;
    uint64_t w = atomic_load_explicit(&h->write_count, memory_order_relaxed);
    uint64_t rd = atomic_load_explicit(&h->read_count, memory_order_acquire);
    if (w - rd >= h->capacity) {
        atomic_fetch_add_explicit(&h->drop_count, 1, memory_order_relaxed);
        return 1;
    }
    /* the write_count store of the previous push before this slot's bytes:
     * an observer that sees the new bytes then sees a count that marks the
     * old record in this slot as overwritten (fr_ring_observe) */
    atomic_thread_fence(memory_order_release);
    store_record(&r->slots[w & (h->capacity - 1)], rec);
    atomic_store_explicit(&h->write_count, w + 1, memory_order_release);
    return 0;
}

uint32_t fr_ring_capacity(const fr_ring *r) { return r->h->capacity; }

uint32_t fr_ring_owner(const fr_ring *r) { return r->owner_uid; }

uint64_t fr_ring_write_count(const fr_ring *r)
{
    return atomic_load_explicit(&r->h->write_count, memory_order_acquire);
}

uint64_t fr_ring_read_count(const fr_ring *r)
{
    return atomic_load_explicit(&r->h->read_count, memory_order_acquire);
}

uint64_t fr_ring_drop_count(const fr_ring *r)
{
    return atomic_load_explicit(&r->h->drop_count, memory_order_relaxed);
}

fr_record *fr_ring_slots(fr_ring *r) { return r->slots; }

int fr_ring_consume(fr_ring *r, uint64_t new_read_count)
{
    if (!r->consumer)
        return FR_ESTATE;
    uint64_t w = fr_ring_write_count(r);
    uint64_t rd = fr_ring_read_count(r);
    if (new_read_count < rd || new_read_count > w)
        return FR_EINVAL;
    atomic_store_explicit(&r->h->read_count, new_read_count,
                          memory_order_release);
    return FR_OK;
}

size_t fr_ring_read(fr_ring *r, fr_record *out, size_t max)
{
    if (!r->consumer)
        return 0;
    uint64_t rd = fr_ring_read_count(r);
    uint64_t w = fr_ring_write_count(r);
    size_t n = (size_t)(w - rd);
    if (n > max)
        n = max;
    uint32_t mask = r->h->capacity - 1;
    for (size_t i = 0; i < n; i++)
        out[i] = r->slots[(rd + i) & mask];
    atomic_store_explicit(&r->h->read_count, rd + n, memory_order_release);
    return n;
}

size_t fr_ring_observe(const fr_ring *r, uint64_t first, size_t n,
                       fr_record *out, size_t *lost)
{
    uint32_t cap = r->h->capacity, mask = cap - 1;
    for (size_t i = 0; i < n; i++)
        load_record(&out[i], &r->slots[(first + i) & mask]);
    atomic_thread_fence(memory_order_acquire); /* the copies before the recheck */
    uint64_t w1 = atomic_load_explicit(&r->h->write_count, memory_order_relaxed);
    /* slot of record m is rewritten while write_count == m + cap: record m
     * is intact iff w1 < m + cap */
    uint64_t oldest_ok = w1 >= cap ? w1 - cap + 1 : 0;
    size_t drop = first >= oldest_ok ? 0 : (size_t)(oldest_ok - first);
    if (drop > n)
        drop = n;
    if (drop)
        memmove(out, out + drop, (n - drop) * sizeof *out);
    *lost = drop;
    return n - drop;
}
