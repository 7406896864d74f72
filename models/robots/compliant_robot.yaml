# The 1-DOF compliant robot of the paper (Section 2, Tables I, II, VI; conventions in docs/modelling.md):
# the control system imposes a trapezoidal position x_c(t) on a slider, connected to the
# flange mass m_r by the lumped spring k_r and damper c_r in parallel. The drive cruises
# until the trigger time + dead_time, then brakes at d_c to rest and holds.
name: compliant_robot
doc: Omron Adept Viper s650 in the approach direction, with its trapezoidal drive
parameters:
  dead_time: {value: 70 ms, nonnegative: true, typical: [0 ms, 200 ms], doc: delay between the impact detection and braking}
  a_c: {value: 5 m/s^2, positive: true, doc: acceleration of the commanded profile}
  d_c: {value: 9 m/s^2, positive: true, doc: deceleration after the dead time}
  v_c: {value: 1 m/s, positive: true, doc: cruise (impact) speed}
  m_r: {value: 5.2 kg, positive: true, doc: reduced mass of the robot}
  k_r: {value: 2.19e5 N/m, positive: true, doc: robot stiffness in the approach direction}
  c_r: {value: 64.7 N.s/m, nonnegative: true, doc: robot damping in the approach direction}
components:
  drive: {type: TrapezoidalDrive, a: a_c, d: d_c, v_cruise: v_c, dead_time: dead_time}
  k_r: {type: Spring, c: k_r}
  c_r: {type: Damper, d: c_r}
  flange: {type: Mass, m: m_r}
connections:
  - [drive.flange, k_r.flange_a, c_r.flange_a]
  - [k_r.flange_b, c_r.flange_b, flange.flange_a]
expose:
  flange: flange.flange_b     # the robot flange, where the end-effector is mounted
  trigger: drive.trigger      # time at which the impact was detected (s)
outputs:
  commanded_velocity: {expr: drive.flange.v, unit: m/s, doc: velocity of the commanded slider}
  flange_velocity: {expr: flange.v, unit: m/s, doc: velocity of the robot flange}
