# AK-HCFS (Section 3.2). `akhcfs` holds akhcfs_sumo.config.AKHCFSConfig; the other sections,
# if any, are merged into the run configuration. Every open choice is explained in docs/paper_readings.md.
akhcfs:
  horizon: 10                 # M [steps] (R21)
  gamma: 0.99                 # Eq. (17) sums and Eq. (21) back-propagation
  q_measure: 0.01             # Pseudo-code 3
  r_measure: 0.01             # Pseudo-code 3
  a1: 1.0                     # Pseudo-code 3
  kalman_iterations: n_minus_1   # n_minus_1 | loop_literal (R20)
  r_actions: [0.0001, 0.001, 0.01, 0.1, 1.0]   # MCTS action set (R22)
  # r_scale: absolute          # absolute | p_n (R = r P_N: H = 1/(1 + r) at every N; docs/akhcfs_selection.md)
  mcts_iterations: 1000       # Section 3.2 B
  mcts_c: 7.0                 # Eq. (21)
  mcts_c_decay: 0.995         # Pseudo-code 4 line 7
  mcts_random: 0.1            # Pseudo-code 4 line 5
  mcts_reward: full           # full | jerk (R23)
  mcts_depth: M               # N | M (R21): M, selected on held-back train events (docs/akhcfs_selection.md)
  mcts_kernel: decided        # decided | lazy | reference | fast_tanh | decided_fast_tanh (paper_readings.md, MCTS kernels)
  trace_decisions: false
# The lookahead's head prediction is `sim.head_prediction` (experiments/default.yaml): constant_speed (R5) |
# constant_accel (the head's acceleration held, by V2V) | oracle (reads the recording: ablation only).
