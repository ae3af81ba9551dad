# The constrained linear MPC on the paper's fast trajectory, q_d1 = sin(2.5 t) (eq. 57), the
# paper's model and rig; Table II window.  |tau| <= 0.5 N·m on every move, solved in the tick.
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
  kind: mpc
  mpc:
    horizon: 20                 # N moves; terminal cost from the Riccati solution
    block: 10                   # each move held 10 periods: a 200 ms horizon
    q: [20.0, 60.0, 1.0, 1.0]   # Q diagonal (q1, q2, dq1, dq2): 1/rad², s²/rad²
    r: 1.0                      # R, 1/(N·m)²
    tau_max_nm: 0.5             # the hard bound of every move, N·m (<= safety.tau_max_nm);
                                # the LQG clamped at 0.5 N·m loses this trajectory
    max_iter: 300               # the iteration budget per tick; more falls back to the LQR law
    tol_nm: 1.0e-5              # converged when no move changes by more than this, N·m
                                # (the DAC's step is 1.2e-3 N·m at 10 N·m full scale)
    friction: viscous
    feedforward: sine

velocity:
  method: kalman      # the steady-state Kalman filter per joint (docs/velocity.md)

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
