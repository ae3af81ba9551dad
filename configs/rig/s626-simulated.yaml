# The rig of configs/rig/s626.yaml on the SIMULATED Sensoray board built with
# the package (a comedilib look-alike over the C plant): a dry run of the
# hardware path without the hardware.  The stock driver's 1x decoding:
# 1000 counts/rev.  Runs the paper's fast tau_fl experiment (omega = 2.5).
# Example amplifier and motor values (not a real rig's).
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

plant:                  # the simulated board's pendulum
  substeps: 10
  tau_max_nm: 10.0      # the simulated amplifier's limit, as torque

backend:
  kind: s626
  s626:
    device: /dev/comedi0
    library: simulated
    encoder_channels: [0, 1]
    encoder_signs: [1, 1]
    counts_per_rev: [1000, 1000]
    pendulum_at_start: upright  # the paper's experiments start upright
    amp_gain_a_per_v: 2.0
    motor_kt_nm_per_a: 0.5      # 10 V -> 10 N·m
    tau_max_nm: 10.0
    io: combined
    torque_sign: 1
    charge_pump:        # toggled every tick; the amplifier's enable needs it (docs/safety.md)
      enabled: true
      subdevice: 2
      channel: 0
  simulated:
    start: upright
    reset: true
    # the simulated amplifier's enable drops this long after the pump stops
    # (a stalled or killed process, a vanished board); a VM stall longer than
    # this drops it too, as a real charge pump would
    amp_enable_drop_s: 0.05

loop:
  period_s: 0.001
  pacing: realtime
  require_realtime: false

safety:
  q2_limit_rad: 0.5
  tau_max_nm: 10.0
  heartbeat_timeout_s: 0.5
  # a shared VM can stall a process for 100 ms; on a real rig keep this low
  max_consecutive_overruns: 250

arming:
  catch_hold_s: 0.05

experiment:
  duration_s: 15.0
  window_s: [9.97, 15.0]
