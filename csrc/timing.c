/* timing.c -- the loop's log-spaced timing histograms and worst ticks
 * (the layout is in furuta.h).  Like cyclictest's histogram: a plain array
 * in the statistics, counted by the tick itself, no allocation; unlike it,
 * log-spaced, so one histogram spans a 1 us wake and a 30 ms stall. */
#include "loop_internal.h"

int fr_logh_index(int64_t ns)
{
    if (ns < 1024)
        return 0;
    int o = 63 - __builtin_clzll((uint64_t)ns); /* 2^o <= ns < 2^(o+1) */
    int s = (int)(((uint64_t)ns >> (o - 2)) & 3u);
    int i = 1 + (o - 10) * 4 + s;
    return i < FR_LOGH_BUCKETS ? i : FR_LOGH_BUCKETS - 1;
}

int64_t fr_logh_edge_ns(int i)
{
    if (i <= 0)
        return 0;
    int o = 10 + (i - 1) / 4, s = (i - 1) % 4;
    return ((int64_t)(4 + s) << o) / 4;
}

/* one value into a histogram and its worst ticks, as seqlock stores */
void fr_timing_add(uint64_t *hist, fr_worst *worst, uint64_t tick, int64_t ns)
{
    int i = fr_logh_index(ns);
    FR_PUB_STORE(hist[i], hist[i] + 1);
    int min = 0;
    for (int k = 1; k < FR_WORST_TICKS; k++)
        if (worst[k].ns < worst[min].ns)
            min = k;
    if (ns > worst[min].ns) {
        FR_PUB_STORE(worst[min].tick, tick);
        FR_PUB_STORE(worst[min].ns, ns);
    }
}

void fr_timing_reset(fr_stats *st)
{
    for (int k = 0; k < FR_WORST_TICKS; k++)
        st->worst_lat[k].ns = st->worst_comp[k].ns = st->worst_io[k].ns = -1;
    st->io_max_ns = INT64_MIN;
}
