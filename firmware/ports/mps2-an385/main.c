/* main.c -- the firmware on ARM's MPS2 AN385 (Cortex-M3) as QEMU emulates
 * it (qemu-system-arm -M mps2-an385): the portable core on CMSDK UART0 and
 * a CMSDK timer as the device clock.  The machine has no encoders or motor,
 * so the C plant model (csrc/plant.c) is compiled in as both: the image
 * speaks the real protocol over a real UART, and tests/link/test_qemu.py
 * drives it end to end.  Bare metal: no OS, no heap. */
#include <stdint.h>
#include <string.h>

#include "device.h"
#include "furuta.h"

#define UART0 0x40004000u
#define UART_DATA (*(volatile uint32_t *)(UART0 + 0x00))
#define UART_STATE (*(volatile uint32_t *)(UART0 + 0x04))
#define UART_CTRL (*(volatile uint32_t *)(UART0 + 0x08))
#define UART_BAUDDIV (*(volatile uint32_t *)(UART0 + 0x10))
#define TIMER0 0x40000000u
#define TIM_CTRL (*(volatile uint32_t *)(TIMER0 + 0x00))
#define TIM_VALUE (*(volatile uint32_t *)(TIMER0 + 0x04))
#define TIM_RELOAD (*(volatile uint32_t *)(TIMER0 + 0x08))
#define SYSCLK_HZ 25000000u

static fd_device dev;
static fr_plant plant;
static float out_now;
static uint64_t ticks_total; /* timer ticks, extended past the 32-bit wrap */
static uint32_t last_val;

/* the device clock, us (the 25 MHz down-counter, extended) */
static uint32_t now_us(void)
{
    uint32_t v = TIM_VALUE;
    ticks_total += (uint32_t)(last_val - v);
    last_val = v;
    return (uint32_t)(ticks_total / (SYSCLK_HZ / 1000000u));
}

static void read_counts(void *ctx, int32_t c[2])
{
    (void)ctx;
    for (int j = 0; j < 2; j++) {
        double z = j == 1 ? 3.14159265358979 : 0.0; /* boots hanging */
        double n = (plant.x[j] - z) * (double)dev.cfg.counts_per_rev[j] / 6.28318530717959;
        c[j] = (int32_t)(n >= 0 ? n + 0.5 : n - 0.5);
    }
}

static void apply(void *ctx, float out, int enable)
{
    (void)ctx;
    out_now = enable ? out : 0.0f; /* enable off: the amplifier is off */
}

static void send(void *ctx, const uint8_t *p, uint32_t n)
{
    (void)ctx;
    for (uint32_t i = 0; i < n; i++) {
        while (UART_STATE & 1u) /* TX full */
            ;
        UART_DATA = p[i];
    }
}

int main(void)
{
    UART_BAUDDIV = SYSCLK_HZ / 921600u;
    UART_CTRL = 3u; /* TX and RX on */
    TIM_RELOAD = 0xFFFFFFFFu;
    TIM_VALUE = 0xFFFFFFFFu;
    TIM_CTRL = 1u;
    last_val = TIM_VALUE;

    fr_plant_params pp;
    memset(&pp, 0, sizeof pp);
    const double theta[9] = {0.0619, 0.0149, 0.0185, 0.0131, 0.5076,
                             0.0083, 0.0007, 0.0188, 0.0087};
    memcpy(pp.model.theta, theta, sizeof theta);
    pp.model.beta = 100.0;
    pp.substeps = 2;
    pp.tau_max_nm = 10.0;
    pp.x0[1] = 3.14159265358979; /* hanging */
    fr_plant_init(&plant, &pp);

    fd_config cfg;
    memset(&cfg, 0, sizeof cfg);
    memcpy(cfg.board, "mps2-an385-qemu", 16);
    cfg.serial = 0x385u;
    cfg.counts_per_rev[0] = cfg.counts_per_rev[1] = 4096;
    cfg.output_lsb = 1e-4f;
    cfg.output_max = 1.0f;
    cfg.arm_limit_rad = 1.0f;
    cfg.watchdog_us = 50000;   /* emulation is slow: 50 ms by default */
    cfg.watchdog_min_us = 1000;
    cfg.watchdog_max_us = 1000000;
    cfg.version = FL_VERSION;
    fd_port port = {0, read_counts, apply, send};
    fd_init(&dev, &cfg, &port);

    uint32_t plant_us = now_us();
    for (;;) {
        while (UART_STATE & 2u) /* RX full */
            fd_rx_byte(&dev, (uint8_t)UART_DATA, now_us());
        uint32_t t = now_us();
        fd_poll(&dev, t);
        /* the plant moves with the device clock, 1 ms steps, output held */
        while ((uint32_t)(t - plant_us) >= 1000u) {
            fr_plant_step(&plant, (double)out_now, 1e-3);
            plant_us += 1000u;
        }
    }
}

/* ---- startup: vector table, .data/.bss, then main ----------------------- */
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

void reset_handler(void)
{
    uint32_t *s = &_sidata, *d = &_sdata;
    while (d < &_edata)
        *d++ = *s++;
    for (d = &_sbss; d < &_ebss;)
        *d++ = 0;
    main();
    for (;;)
        ;
}

static void fault_handler(void)
{
    /* a fault in the firmware: the output off, and stay there */
    out_now = 0.0f;
    for (;;)
        ;
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), reset_handler, fault_handler, fault_handler, fault_handler,
    fault_handler, fault_handler, 0, 0, 0, 0, fault_handler, fault_handler, 0,
    fault_handler, fault_handler,
};
