# The real rig: a Sensoray 626 through the kernel's comedi s626 driver.
# Every value marked REQUIRED must be measured on your rig; until it is,
# `furuta-rt check --config configs/rig/s626.yaml` fails and nothing starts.
# Copy this file to /etc/furuta-rt/rig.yaml for the systemd service.
model:                  # Table I: identify your own rig's with `furuta-rt identify` (docs/commissioning.md)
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
  # with the stock driver's 1x decoding one count is 6.3 mrad, a 6.3 rad/s
  # step of the backward difference at 1 kHz: a steady-state Kalman filter
  # per joint (docs/velocity.md), its measurement noise from counts_per_rev.
  # The constant-acceleration model needs no plant model; once the model
  # (theta1..theta9) is identified on your rig, `model: plant` with
  # plant_process_noise [1.0e-4, 1.0e-4] rad²/s³ is smoother still.
  method: kalman
  kalman:
    model: acceleration
    process_noise: [100.0, 100.0]   # rad²/s⁵
    position: measured
  cutoff_hz: 50.0                   # for `set velocity.method=filtered`

reference:
  shape: sine
  amplitude_rad: 1.0
  omega_rad_s: 1.0
  ramp_s: 2.0           # start gently: no de1(0) = omega kick on the real arm

backend:
  kind: s626
  s626:
    device: /dev/comedi0
    library: libcomedi.so.0
    ao_subdevice: 1
    ao_channel: 0
    counter_subdevice: 5
    encoder_channels: [0, 1]    # 0A arm, 1A pendulum
    encoder_signs: null         # REQUIRED, e.g. [1, -1]: `furuta-rt hw calibrate` finds them (q1 grows counter-clockwise, q2 clockwise, Fig. 1)
    counts_per_rev: null        # REQUIRED, e.g. [1000, 1000] with the stock driver (1x): `hw calibrate` counts them
    pendulum_at_start: null     # REQUIRED: hanging (normal) or upright
    torque_sign: null           # -1 if the motor is wired backwards: `hw calibrate` measures it (null: +1, with a warning)
    amp_gain_a_per_v: null      # REQUIRED: the 30A20AC's current-mode gain, A/V
    motor_kt_nm_per_a: null     # REQUIRED: the motor's torque constant, N·m/A
    tau_max_nm: null            # REQUIRED: amplifier current limit x Kt, N·m
    io: combined                # one comedi_do_insnlist per tick
    charge_pump:                # toggled every tick: wire it to the amplifier's enable
      enabled: true             # through a charge pump (docs/safety.md)
      subdevice: 2
      channel: 0

loop:
  period_s: 0.001
  pacing: realtime
  priority: 80
  require_realtime: true

safety:
  q2_limit_rad: 0.5
  q1_limit_rad: 3.0
  dq1_limit_rad_s: 30.0
  dq2_limit_rad_s: 30.0
  jump_limit_rad: 0.2
  tau_max_nm: 1.0
  heartbeat_timeout_s: 0.2
  max_consecutive_overruns: 20
  encoder_stale_s: 0.5          # off (0) for regulation at a constant reference

arming:                         # there is no swing-up: lift the pendulum by hand
  catch_q2_rad: 0.05
  catch_speed_rad_s: 0.5
  catch_hold_s: 0.5
  timeout_s: 60.0

experiment:
  duration_s: 15.0
  window_s: [8.71, 15.0]

daemon:
  allow_groups: [furuta-rt]
  user: furuta-rt   # the unit's User=: clients trust a socket of this user (docs/safety.md)
