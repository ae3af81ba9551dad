/* ring.h -- the log ring: single producer (the RT thread), single consumer
 * (the drain), lock-free with C11 atomics, fixed-size fr_record slots, in a
 * POSIX shared-memory segment so another process can read it.
 *
 * Layout of the segment (version 1), little-endian as the host:
 *   offset   0  u32 magic 'FRNG' (0x474e5246)   u32 version (1)
 *   offset   8  u32 record_size                  u32 capacity (power of 2)
 *   offset  16  u64 data_offset (256)
 *   offset  24  i32 writer_pid (the creating process; a later start reclaims
 *               the segment of a writer that is gone)
 *   offset  64  u64 write_count  (producer; release)
 *   offset 128  u64 read_count   (consumer; release)
 *   offset 192  u64 drop_count   (producer)
 *   offset 256  capacity * record_size bytes of records; record n is in
 *               slot n % capacity.
 * The producer never waits: when write_count - read_count == capacity the
 * record is dropped and drop_count incremented.  An observer that does not
 * consume (a live dump) copies slots, then (after an acquire fence) re-reads
 * write_count: record n is intact iff write_count_after < n + capacity
 * (its slot is rewritten while write_count == n + capacity): fr_ring_observe. */
#ifndef FURUTA_RING_H
#define FURUTA_RING_H

#include <stdatomic.h>

#include "furuta.h"

#define FR_RING_MAGIC 0x474e5246u
#define FR_RING_VERSION 1u
#define FR_RING_DATA_OFFSET 256u

typedef struct {
    uint32_t magic, version;
    uint32_t record_size, capacity;
    uint64_t data_offset;
    int32_t writer_pid;
    char _pad0[64 - 28];
    _Atomic uint64_t write_count;
    char _pad1[64 - 8];
    _Atomic uint64_t read_count;
    char _pad2[64 - 8];
    _Atomic uint64_t drop_count;
    char _pad3[64 - 8];
} fr_ring_hdr;

struct fr_ring {
    fr_ring_hdr *h;
    fr_record *slots;
    size_t map_size;
    int shared;   /* 1: mmap of a shm segment; 0: private heap memory */
    int consumer; /* 1: may consume (commit read_count); 0: observer */
    uint32_t owner_uid; /* the segment's owner at open or create */
};

#endif
