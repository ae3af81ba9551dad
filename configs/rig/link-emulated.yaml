# The paper's fast tau_fl experiment (omega = 2.5) through the EMULATED
# serial-link device: the firmware's host port (firmware/ports/host), the C
# plant as its motor and pendulum, behind a pseudo-terminal.  `furuta-rt run
# --config configs/rig/link-emulated.yaml` builds it if needed, starts it,
# talks the link protocol to it (docs/link-protocol.md) and stops it.
# 4096 counts/rev (a hobby rig's 1024-line encoder in 4x decoding).
model:
  theta1: 0.0619
  theta2: 0.0149
  theta3: 0.0185
  theta4: 0.0131
  theta5: 0.5076
  theta6: 0.0083
  theta7: 0.0007
  theta8: 0.0188
  theta9: 0.0087
  beta: 100.0

controller:
  kind: fl
  fl: {kp: 2.0, delta1: 6.0, delta2: 8.0}

velocity:
  # 1000 counts/rev: the steady-state Kalman filter (docs/velocity.md); the
  # simulated board's pendulum is the model, so the plant model predicts it
  method: kalman
  kalman:
    model: plant
    plant_process_noise: [1.0e-4, 1.0e-4]   # rad²/s³
    position: measured

reference:
  shape: sine
  amplitude_rad: 1.0
  omega_rad_s: 2.5

plant:                  # the emulated device's pendulum
  substeps: 10
  tau_max_nm: 10.0      # the emulated amplifier's limit, as torque

backend:
  kind: link
  link:
    counts_per_rev: [4096, 4096]
    encoder_signs: [1, 1]
    pendulum_at_start: upright  # the paper's experiments start upright
    # the device drops its output this long after the last command.  On a real
    # board keep the default 5 ms (5 periods); a shared VM's pseudo-terminal
    # can hold bytes back for several ms (its kernel worker is not real-time)
    watchdog_s: 0.02
    # a shared VM can stall a process for tens of ms; on a real rig keep this at 3
    max_missed: 50
    rx_priority: 81             # the receive thread, just above the loop
    # placement (docs/link-protocol.md, "Timing"): the loop, the receive
    # thread and the device on CPU 0 (their work is one sequence, command ->
    # device -> answer, so one CPU serves it; on CPU 1 the device waited
    # behind kernel threads there); this process's other threads are kept
    # off loop.cpu, so the tty worker a tick's write wakes on CPU 0 waits
    # behind no thread of ours.  On the host, `furuta-rt hw isolate --config
    # THIS` (root) gives CPU 0 to the loop: the unbound workqueues on it, the
    # movable kernel threads off it
    rx_cpu: 0
    emulated:
      enabled: true
      time_base: wall           # 'ticks' for free-run (deterministic)
      counts_per_rev: 4096
      output_max_nm: 2.0        # the device's own clamp
      arm_limit_rad: 3.0        # the device's own arm limit
      rt_priority: 79           # the device process, just below the loop
      cpu: 0                    # with the loop (above)

loop:
  period_s: 0.001
  cpu: 0
  pacing: realtime
  require_realtime: false

safety:
  q2_limit_rad: 0.5
  tau_max_nm: 2.0
  heartbeat_timeout_s: 0.5
  # a shared VM can stall a process for 100 ms; on a real rig keep this low
  max_consecutive_overruns: 250

arming:
  catch_hold_s: 0.05

experiment:
  duration_s: 15.0
  window_s: [9.97, 15.0]
