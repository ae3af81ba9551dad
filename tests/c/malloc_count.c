/* malloc_count.c -- an LD_PRELOAD shim that counts calls into the malloc
 * family while armed (shim_arm(1)), from any thread.  Used by
 * tests/test_noalloc.py to show that the tick allocates nothing. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <stdatomic.h>
#include <stddef.h>
#include <string.h>

static _Atomic int armed;
static _Atomic unsigned long count;

static void *(*real_malloc)(size_t);
static void *(*real_calloc)(size_t, size_t);
static void *(*real_realloc)(void *, size_t);
static int (*real_posix_memalign)(void **, size_t, size_t);
static void *(*real_aligned_alloc)(size_t, size_t);

/* dlsym may itself call calloc: serve it from a static buffer */
static char boot[4096];
static size_t boot_used;
static int resolving;

static void resolve(void)
{
    if (real_malloc || resolving)
        return;
    resolving = 1;
    real_malloc = dlsym(RTLD_NEXT, "malloc");
    real_calloc = dlsym(RTLD_NEXT, "calloc");
    real_realloc = dlsym(RTLD_NEXT, "realloc");
    real_posix_memalign = dlsym(RTLD_NEXT, "posix_memalign");
    real_aligned_alloc = dlsym(RTLD_NEXT, "aligned_alloc");
    resolving = 0;
}

static void note(void)
{
    if (atomic_load_explicit(&armed, memory_order_relaxed))
        atomic_fetch_add(&count, 1);
}

void shim_arm(int on) { atomic_store(&armed, on); }
unsigned long shim_count(void) { return atomic_load(&count); }
void shim_reset(void) { atomic_store(&count, 0); }

void *malloc(size_t n)
{
    resolve();
    note();
    return real_malloc(n);
}

void *calloc(size_t a, size_t b)
{
    if (!real_calloc) {
        resolve();
        if (!real_calloc) { /* inside dlsym */
            size_t n = (a * b + 15) & ~(size_t)15;
            if (boot_used + n > sizeof boot)
                return NULL;
            void *p = boot + boot_used;
            boot_used += n;
            memset(p, 0, n);
            return p;
        }
    }
    note();
    return real_calloc(a, b);
}

void *realloc(void *p, size_t n)
{
    resolve();
    note();
    return real_realloc(p, n);
}

int posix_memalign(void **p, size_t a, size_t n)
{
    resolve();
    note();
    return real_posix_memalign(p, a, n);
}

void *aligned_alloc(size_t a, size_t n)
{
    resolve();
    note();
    return real_aligned_alloc(a, n);
}

void free(void *p)
{
    static void (*real_free)(void *);
    if ((char *)p >= boot && (char *)p < boot + sizeof boot)
        return;
    if (!real_free)
        real_free = dlsym(RTLD_NEXT, "free");
    real_free(p);
}
