/* board.h -- what the Nucleo-F411RE port drives (docs/firmware.md has the
 * wiring).  Change these for your motor and amplifier, then rebuild. */
#ifndef FURUTA_FW_BOARD_H
#define FURUTA_FW_BOARD_H

#define BOARD_NAME "nucleo-f411re"
#define BOARD_BAUD 921600u          /* USART2, the ST-LINK's virtual COM port */
#define BOARD_COUNTS_PER_REV 4096u  /* 1024-line encoders, 4x decoding in the timers */
/* the amplifier: a current-mode servo amplifier with a PWM set value
 * (maxon ESCON style: 10 % = -I_max, 50 % = 0, 90 % = +I_max) and an
 * enable input (high = enabled, 10 kOhm pull-down: off while the MCU resets) */
#define BOARD_KT_NM_PER_A 0.0302f   /* the motor's torque constant */
#define BOARD_IMAX_A 2.0f           /* the amplifier's set-value range */
#define BOARD_OUTPUT_MAX_NM 0.06f   /* the clamp the board enforces (<= KT * IMAX) */
#define BOARD_ARM_LIMIT_RAD 2.5f    /* the arm's travel before its hard stops */
#define BOARD_WATCHDOG_US 5000u     /* the command watchdog by default (5 periods) */
#define BOARD_PWM_HZ 20000u

#endif
