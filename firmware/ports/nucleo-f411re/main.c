/* main.c -- the firmware on an ST Nucleo-F411RE (STM32F411RE, Cortex-M4F,
 * 96 MHz from the HSI through the PLL): the portable core (firmware/core)
 * on the board's peripherals, bare metal, registers by address.
 *
 *   TIM2 (32-bit)  encoder mode, arm:      PA0 (A0) / PA1 (A1), AF1
 *   TIM3 (16-bit)  encoder mode, pendulum: PB4 (D5) / PB5 (D4), AF2, extended
 *   TIM1 CH1       PWM set value to the amplifier: PA8 (D7), AF1, 20 kHz
 *   PA9 (D8)       amplifier enable, push-pull, high = on (pull-down on the line)
 *   USART2         PA2/PA3, the ST-LINK virtual COM port, 921600 8N1, RX by IRQ
 *   TIM5 (32-bit)  the device clock, 1 MHz
 *   IWDG           the hardware watchdog, ~10 ms: a hung firmware resets, and
 *                  a reset leaves the enable pin an input (pulled down: off)
 * Wiring, flashing and bring-up: docs/firmware.md. */
#include <stdint.h>
#include <string.h>

#include "board.h"
#include "device.h"

#define REG(a) (*(volatile uint32_t *)(a))
#define RCC 0x40023800u
#define FLASH_ACR REG(0x40023C00u)
#define GPIOA 0x40020000u
#define GPIOB 0x40020400u
#define TIM1 0x40010000u
#define TIM2 0x40000000u
#define TIM3 0x40000400u
#define TIM5 0x40000C00u
#define USART2 0x40004400u
#define IWDG 0x40003000u
#define NVIC_ISER1 REG(0xE000E104u)
/* timer registers */
#define CR1 0x00u
#define SMCR 0x08u
#define DIER 0x0Cu
#define EGR 0x14u
#define CCMR1 0x18u
#define CCER 0x20u
#define CNT 0x24u
#define PSC 0x28u
#define ARR 0x2Cu
#define CCR1 0x34u
#define BDTR 0x44u
/* USART registers */
#define SR 0x00u
#define DR 0x04u
#define BRR 0x08u
#define UCR1 0x0Cu

static fd_device dev;
static fd_enc pend_enc;
static volatile uint8_t rxq[256];
static volatile uint8_t rx_head, rx_tail;

static void gpio_af(uint32_t port, int pin, uint32_t af)
{
    REG(port + 0x00) = (REG(port + 0x00) & ~(3u << (2 * pin))) | (2u << (2 * pin));
    uint32_t afr = port + (pin < 8 ? 0x20u : 0x24u);
    int sh = 4 * (pin & 7);
    REG(afr) = (REG(afr) & ~(15u << sh)) | (af << sh);
}

static void clock_96mhz(void)
{
    FLASH_ACR = 3u | (1u << 8) | (1u << 9) | (1u << 10); /* 3 WS, prefetch, caches */
    /* PLL from HSI 16 MHz: M 16, N 192, P 2 -> 96 MHz; Q 4 -> 48 MHz */
    REG(RCC + 0x04) = 16u | (192u << 6) | (0u << 16) | (0u << 22) | (4u << 24);
    REG(RCC + 0x00) |= 1u << 24; /* PLLON */
    while (!(REG(RCC + 0x00) & (1u << 25)))
        ;
    REG(RCC + 0x08) = (4u << 10) | 2u; /* APB1 /2 (48 MHz), APB2 /1, SYSCLK = PLL */
    while (((REG(RCC + 0x08) >> 2) & 3u) != 2u)
        ;
}

static void encoder(uint32_t tim, uint32_t arr)
{
    REG(tim + SMCR) = 3u;                       /* encoder mode 3: 4x */
    REG(tim + CCMR1) = 1u | (1u << 8) | (3u << 4) | (3u << 12); /* TI1, TI2, filter 3 */
    REG(tim + CCER) = 0u;
    REG(tim + ARR) = arr;
    REG(tim + CNT) = 0u;
    REG(tim + CR1) = 1u;
}

static uint32_t now_us(void) { return REG(TIM5 + CNT); }

static void read_counts(void *ctx, int32_t c[2])
{
    (void)ctx;
    c[0] = (int32_t)REG(TIM2 + CNT); /* 32 bits: no extension needed */
    c[1] = fd_enc_extend(&pend_enc, (uint16_t)REG(TIM3 + CNT));
}

static void apply(void *ctx, float out, int enable)
{
    (void)ctx;
    uint32_t arr = REG(TIM1 + ARR) + 1u;
    float i = out / BOARD_KT_NM_PER_A;
    float duty = 0.5f + 0.4f * (i / BOARD_IMAX_A); /* 10 % .. 90 % */
    if (!enable || duty < 0.1f || duty > 0.9f)
        duty = 0.5f; /* zero set value; with the enable off the amplifier is off */
    REG(TIM1 + CCR1) = (uint32_t)(duty * (float)arr);
    if (enable)
        REG(GPIOA + 0x18) = 1u << 9;         /* enable on */
    else
        REG(GPIOA + 0x18) = 1u << (9 + 16);  /* enable off */
}

static void send(void *ctx, const uint8_t *p, uint32_t n)
{
    (void)ctx;
    for (uint32_t k = 0; k < n; k++) {
        while (!(REG(USART2 + SR) & (1u << 7))) /* TXE */
            ;
        REG(USART2 + DR) = p[k];
    }
}

void usart2_irq(void)
{
    uint32_t sr = REG(USART2 + SR);
    if (sr & ((1u << 5) | (1u << 3))) { /* RXNE or overrun: read DR clears both */
        uint8_t b = (uint8_t)REG(USART2 + DR);
        if ((uint8_t)(rx_head + 1) != rx_tail) {
            rxq[rx_head] = b;
            rx_head++;
        }
    }
}

int main(void)
{
    /* the enable pin first: an output driven low before anything else runs */
    REG(RCC + 0x30) |= 1u | 2u; /* GPIOA, GPIOB */
    REG(GPIOA + 0x18) = 1u << (9 + 16);
    REG(GPIOA + 0x00) = (REG(GPIOA + 0x00) & ~(3u << 18)) | (1u << 18);
    /* the hardware watchdog: LSI 32 kHz / 4, reload 80: about 10 ms */
    REG(IWDG + 0x00) = 0xCCCCu;
    REG(IWDG + 0x00) = 0x5555u;
    REG(IWDG + 0x04) = 0u;
    REG(IWDG + 0x08) = 80u;
    REG(IWDG + 0x00) = 0xAAAAu;

    clock_96mhz();
    REG(RCC + 0x40) |= 1u | 2u | 8u | (1u << 17); /* TIM2, TIM3, TIM5, USART2 */
    REG(RCC + 0x44) |= 1u;                        /* TIM1 */

    gpio_af(GPIOA, 0, 1); /* TIM2 CH1/CH2 */
    gpio_af(GPIOA, 1, 1);
    gpio_af(GPIOB, 4, 2); /* TIM3 CH1/CH2 */
    gpio_af(GPIOB, 5, 2);
    gpio_af(GPIOA, 8, 1); /* TIM1 CH1 */
    gpio_af(GPIOA, 2, 7); /* USART2 TX/RX */
    gpio_af(GPIOA, 3, 7);
    encoder(TIM2, 0xFFFFFFFFu);
    encoder(TIM3, 0xFFFFu);

    REG(TIM5 + PSC) = 96u - 1u; /* APB1 timers at 96 MHz: 1 MHz */
    REG(TIM5 + ARR) = 0xFFFFFFFFu;
    REG(TIM5 + EGR) = 1u;
    REG(TIM5 + CR1) = 1u;

    REG(TIM1 + PSC) = 0u;
    REG(TIM1 + ARR) = 96000000u / BOARD_PWM_HZ - 1u;
    REG(TIM1 + CCMR1) = (6u << 4) | (1u << 3); /* PWM mode 1, preload */
    REG(TIM1 + CCER) = 1u;
    REG(TIM1 + BDTR) = 1u << 15; /* main output enable */
    REG(TIM1 + CCR1) = (REG(TIM1 + ARR) + 1u) / 2u;
    REG(TIM1 + EGR) = 1u;
    REG(TIM1 + CR1) = 1u;

    REG(USART2 + BRR) = (48000000u + BOARD_BAUD / 2u) / BOARD_BAUD;
    REG(USART2 + UCR1) = (1u << 13) | (1u << 5) | (1u << 3) | (1u << 2); /* UE RXNEIE TE RE */
    NVIC_ISER1 = 1u << (38 - 32);

    fd_config cfg;
    memset(&cfg, 0, sizeof cfg);
    memcpy(cfg.board, BOARD_NAME, sizeof BOARD_NAME);
    cfg.serial = REG(0x1FFF7A10u) ^ REG(0x1FFF7A14u) ^ REG(0x1FFF7A18u); /* unique ID */
    cfg.counts_per_rev[0] = cfg.counts_per_rev[1] = BOARD_COUNTS_PER_REV;
    cfg.output_lsb = 1e-5f; /* 10 uN*m per LSB: +-0.33 N*m in an int16 */
    cfg.output_max = BOARD_OUTPUT_MAX_NM;
    cfg.arm_limit_rad = BOARD_ARM_LIMIT_RAD;
    cfg.watchdog_us = BOARD_WATCHDOG_US;
    cfg.watchdog_min_us = 1000u;
    cfg.watchdog_max_us = 500000u;
    cfg.version = FL_VERSION;
    fd_port port = {0, read_counts, apply, send};
    fd_init(&dev, &cfg, &port);

    for (;;) {
        while (rx_tail != rx_head) {
            uint8_t b = rxq[rx_tail];
            rx_tail++;
            fd_rx_byte(&dev, b, now_us());
        }
        uint32_t t = now_us();
        fd_poll(&dev, t);
        int32_t c[2];
        read_counts(0, c); /* the 16-bit counter is extended in every pass */
        REG(IWDG + 0x00) = 0xAAAAu; /* the main loop runs: refresh the watchdog */
    }
}

/* ---- startup ----------------------------------------------------------- */
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

void reset_handler(void)
{
    uint32_t *s = &_sidata, *d = &_sdata;
    while (d < &_edata)
        *d++ = *s++;
    for (d = &_sbss; d < &_ebss;)
        *d++ = 0;
    /* the FPU on (CP10, CP11) before any float */
    REG(0xE000ED88u) |= 0xFu << 20;
    main();
    for (;;)
        ;
}

static void fault_handler(void)
{
    REG(GPIOA + 0x18) = 1u << (9 + 16); /* enable off, then let the IWDG reset */
    for (;;)
        ;
}

#define V(f) ((void (*)(void))(f))
__attribute__((section(".vectors"), used)) static void (*const vectors[16 + 39])(void) = {
    [0] = V(&_estack), [1] = reset_handler, [2] = fault_handler, [3] = fault_handler,
    [4] = fault_handler, [5] = fault_handler, [6] = fault_handler, [11] = fault_handler,
    [14] = fault_handler, [15] = fault_handler, [16 + 38] = usart2_irq,
};
