# A rig of today: a microcontroller board (STM32 Nucleo-F411RE, docs/firmware.md)
# over USB (its ST-LINK's virtual COM port, a UART at 921600 baud on the
# board) running the firmware of firmware/ports/nucleo-f411re.  The board
# enforces its own watchdog, output clamp and arm limit; the host trips on
# link faults by name.  Runs the paper's fast tau_fl experiment.  The values
# marked MEASURE come from the rig: `furuta-rt hw probe --config this` first.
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


backend:
  kind: link
  link:
    device: /dev/ttyACM0        # the Nucleo's ST-LINK virtual COM port
    baud: 921600
    counts_per_rev: [4096, 4096]  # MEASURE: 1024-line encoders in the timers' 4x mode
    encoder_signs: [1, 1]         # MEASURE with hw probe: q1 counter-clockwise, q2 clockwise
    torque_sign: 1                # MEASURE with hw calibrate
    pendulum_at_start: upright
    watchdog_s: 0.005
    max_missed: 3
    rx_priority: 81               # just above the loop's

loop:
  period_s: 0.001
  pacing: realtime
  require_realtime: true

safety:
  q2_limit_rad: 0.5
  tau_max_nm: 1.0
  heartbeat_timeout_s: 0.5
  max_consecutive_overruns: 3

arming:
  catch_hold_s: 0.05

experiment:
  duration_s: 15.0
  window_s: [9.97, 15.0]
