# CACC of Eqs. (3)-(5) (Milanes and Shladover 2014). Merged over experiments/default.yaml for CONTROLLER=cacc.
cacc:
  kp: 0.45          # [1/s]
  kd: 0.25          # [-]
  t_hw: 0.6         # [s]
  standstill_gap: 2.0   # s_0 added to L in Eq. (5) [m]; 0 = literal (R7)
  e_dot: analytic   # analytic | difference (R7)
