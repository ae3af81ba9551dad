# The paper's experiment: tau_fl, eqs. (9)-(11): the feedback-linearisation tracking controller,
# q_d1 = sin(2.5 t) (eq. 57), fast trajectory; Table II window = two periods of q_d1.
# Aguilar-Avelar & Moreno-Valenzuela, IEEE/ASME TMECH 21(1), 2016, Sec. VI.
model:               # Table I
  theta1: 0.0619      # kg·m²
  theta2: 0.0149      # kg·m²
  theta3: 0.0185      # kg·m²
  theta4: 0.0131      # kg·m²
  theta5: 0.5076      # N·m
  theta6: 0.0083      # N·m·s/rad
  theta7: 0.0007      # N·m·s/rad
  theta8: 0.0188      # N·m
  theta9: 0.0087      # N·m
  beta: 100.0         # s/rad, Sec. VI

controller:
  kind: fl
  fl:
    kp: 2.0          # K_p, 1/s
    delta1: 6.0      # Δ1, 1/s
    delta2: 8.0      # Δ2, 1/s (> κ2 of eq. 66: A is Hurwitz)

velocity:
  method: difference  # eq. (60), the paper's "dirty derivative"

reference:
  shape: sine
  amplitude_rad: 1.0
  omega_rad_s: 2.5
  ramp_s: 0.0         # the paper starts at full amplitude: de1(0) = omega

plant:                # the simulated rig
  substeps: 10        # RK4 substeps per period
  counts_per_rev: 4000  # 1000-line encoders in quadrature, as on the paper's rig
  tau_max_nm: 10.0    # the paper does not state the amplifier limit; 10 N·m never binds here
  initial_state: {q1_rad: 0.0, q2_rad: 0.0, dq1_rad_s: 0.0, dq2_rad_s: 0.0}

loop:
  period_s: 0.001     # T = 1 ms
  pacing: realtime     # paced by the SCHED_FIFO thread; --free-run runs it flat out
  require_realtime: false  # the simulated rig may run without privileges (warns once)

safety:
  q2_limit_rad: 0.5   # below tau_ot's singular |q2| = 0.537 rad and tau_fl's 0.784 rad
  tau_max_nm: 10.0

experiment:
  duration_s: 15.0
  window_s: [9.97, 15]
