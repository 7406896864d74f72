# A compliant 1-DOF robot: a trapezoidal drive moves a slider, which carries the flange
# mass through a spring and a damper (the paper's robot model). Used as a subsystem.
name: robot
parameters:
  dead_time: {value: 70 ms, doc: reaction delay after the trigger}
  v_c: {value: 1 m/s, doc: cruise speed}
components:
  drive: {type: TrapezoidalDrive, a: 5 m/s^2, d: 9 m/s^2, v_cruise: v_c, dead_time: dead_time}
  arm: {type: SpringDamper, c: 2.19e5 N/m, d: 64.7 N.s/m}
  flange: {type: Mass, m: 5.2 kg}
connections:
  - [drive.flange, arm.flange_a]
  - [arm.flange_b, flange.flange_a]
expose:
  flange: flange.flange_b     # where the end-effector is mounted
  trigger: drive.trigger      # time at which to react (signal input, s)
outputs:
  commanded_velocity: drive.flange.v
  flange_velocity: flange.v
