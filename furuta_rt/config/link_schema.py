"""The ``backend.link`` part of the configuration schema: a microcontroller
board over a serial line (docs/link-protocol.md, docs/firmware.md), or the
emulated device (firmware/ports/host) started by the command that runs it.
Kept apart from :mod:`furuta_rt.config.schema`, which only mounts it."""

from __future__ import annotations

from typing import Any, Dict

from furuta_rt.config.field import Field as F

# fmt: off
LINK: Dict[str, Any] = {
    "device": F("str", "/dev/ttyACM0", "the serial device of the board (USB CDC: "
                "/dev/ttyACM*, a USB-UART bridge: /dev/ttyUSB*)"),
    "baud": F("int", 0, "line speed for a UART (115200 .. 2000000); 0 = leave it (USB CDC, "
              "a pseudo-terminal)", ge=0, le=2000000),
    "watchdog_s": F("float", 0.005, "the device's command watchdog, asked at the handshake: "
                    "no valid command for this long and the device drops its output and the "
                    "amplifier enable by itself, s", ge=0.001, le=1.0),
    "handshake_timeout_s": F("float", 0.5, "the device must answer the handshake within "
                             "this, s", gt=0, le=10),
    "counts_per_rev": F("ints", None, "[arm, pendulum] counts per revolution the board must "
                        "report at the handshake (a mismatch is refused); null = take the "
                        "board's (the emulated device: emulated.counts_per_rev)", length=2, ge=1,
                        le=1 << 24, nullable=True),
    "encoder_signs": F("ints", [1, 1], "[arm, pendulum] +1 or -1 so that q follows Fig. 1",
                       length=2, ge=-1, le=1),
    "torque_sign": F("int", 1, "+1, or -1 when the motor turns against the output's sign",
                     ge=-1, le=1),
    "pendulum_at_start": F("str", "hanging", "where the pendulum is when the link opens",
                           choices=("hanging", "upright")),
    "max_missed": F("int", 3, "more than this many samples missed in a row trip "
                    "(missed_frames)", ge=0, le=1000),
    "max_crc_errors": F("int", 10, "more bad frames than this over the run trip (crc)",
                        ge=0, le=1 << 30),
    "max_seq_gaps": F("int", 10, "more device frames lost than this trip (sequence_gap)",
                      ge=0, le=1 << 30),
    "max_stale": F("int", 3, "more samples than this in a row with the device clock "
                   "standing still trip (stale_clock)", ge=0, le=1000),
    "rx_priority": F("int", 0, "SCHED_FIFO priority of the receive thread (0 = normal "
                     "scheduling; on a rig: just above loop.priority)", ge=0, le=99),
    "rx_cpu": F("int", -1, "CPU to pin the receive thread to (-1 = any; docs/link-protocol.md "
                "says where it goes best)", ge=-1, le=63),
    # the emulated device (firmware/build/furuta-dev): started and stopped by
    # the command that runs the config; its plant is plant.* (plant.model)
    "emulated": {
        "enabled": F("bool", False, "start the emulated device (the host port of the "
                     "firmware) behind a pseudo-terminal and talk to it"),
        "time_base": F("str", "wall", "'wall': the emulated pendulum moves with the clock; "
                       "'ticks': one period per command, deterministic (free-run works; the "
                       "device's watchdog is then at least 0.5 s, as free-run is not paced)",
                       choices=("wall", "ticks")),
        "counts_per_rev": F("int", 4096, "the emulated encoders' counts per revolution",
                            ge=1, le=1 << 24),
        "encoder_counts_per_rev": F("int", None, "the emulated encoders' true counts per "
                                    "revolution, whatever the device reports (a firmware built "
                                    "for another encoder; null = counts_per_rev)", ge=1,
                                    le=1 << 24, nullable=True),
        "output_max_nm": F("float", 2.0, "the emulated device's output clamp, N·m",
                           gt=0, le=3.2),
        "arm_limit_rad": F("float", 3.0, "the emulated device's own arm limit (0 = off), rad",
                           ge=0, le=100),
        "arm_encoder_reversed": F("bool", False, "the arm encoder counts down as q1 grows"),
        "pendulum_encoder_reversed": F("bool", False, "the pendulum encoder counts down as "
                                       "q2 grows"),
        "motor_reversed": F("bool", False, "the motor is wired backwards"),
        "amp_gain_factor": F("float", 1.0, "the true torque over the commanded one",
                             gt=0, le=100),
        "rt_priority": F("int", 0, "SCHED_FIFO priority of the emulated device's process "
                         "(0 = normal scheduling; a board's firmware is never descheduled: "
                         "just below loop.priority)", ge=0, le=99),
        "cpu": F("int", -1, "CPU to pin the emulated device's process to (-1 = any)",
                 ge=-1, le=4095),
        "inject": F("strs", [], "faults to inject (docs/firmware.md), e.g. 'drop@500x3'"),
    },
}
# fmt: on
