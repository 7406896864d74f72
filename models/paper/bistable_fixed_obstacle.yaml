# The paper's bistable end-effector on the compliant robot hits a fixed obstacle 0.2 m ahead (Tables II, VI, VII);
# Figs. 10 and 12 of the paper. Parameters and conventions: docs/modelling.md.
name: bistable_fixed_obstacle
doc: bistable end-effector, impact on a fixed obstacle
parameters:
  dead_time: {value: 70 ms, nonnegative: true, typical: [0 ms, 200 ms], doc: reaction dead time DT}
subsystems:
  robot: {file: ../robots/compliant_robot.yaml, parameters: {dead_time: dead_time, a_c: 1 m/s^2, d_c: 2 m/s^2, v_c: 0.25 m/s}}
  effector: {file: ../effectors/bistable.yaml, parameters: {k_fe: 2.25e6 N/m, c_fe: 235 N.s/m, k_be: 2.25e6 N/m^1.5, chi_be: 3.15e7 N.s/m^2.5}}
components:
  obstacle: {type: Fixed, s0: 0.2 m}
  contact: {type: HuntCrossleyContact, k: 0.6e5 N/m^1.5, chi: 9e4 N.s/m^2.5}
connections:
  - [robot.flange, effector.mount]
  - [effector.detect, robot.trigger]
  - [effector.tool, contact.flange_a]
  - [contact.flange_b, obstacle.flange]
outputs:
  flange_force: {expr: robot.flange.f, unit: N, doc: force of the end-effector on the robot flange (+x pulls it forward)}
  push_force: {expr: -flange_force, unit: N, doc: "force on the robot flange, positive when it pushes the robot back"}
  commanded_velocity: {expr: robot.commanded_velocity, unit: m/s}
  flange_velocity: {expr: robot.flange_velocity, unit: m/s}
  gripper_velocity: {expr: effector.gripper_velocity, unit: m/s}
  slider_x: {expr: effector.slider_x, unit: m, doc: slider position from the neutral position}
  stroke: {expr: effector.stroke, unit: m, doc: push-back of the gripper from its forward end-stop}
  push_force_nonneg: {expr: "max(push_force, 0)", unit: N}
  pull_force_nonneg: {expr: "max(flange_force, 0)", unit: N}
metrics:
  detection_time: {event: effector.sensor.fired}
  peak_push_force: {max: push_force_nonneg}
  peak_pull_force: {max: pull_force_nonneg}
  max_stroke: {max: effector.stroke}
  min_slider_x: {min: slider_x}
  impulse_on_robot: {integral: push_force}  # N.s, the push on the robot flange integrated over the run (a pull counts negative)
simulation: {t_end: 1.35 s, dt: 0.5 ms, rtol: 1e-8, atol: 1e-10}
# Start at static equilibrium: the effector's states (slider on its forward stop, the stop
# compressed by the chevron spring's force) are released and solved for der(state) = 0 at t = 0.
# Newton starts 10 um into the stop (its start value + 1e-5 m): from the stop's edge, where the
# stop exerts no force yet, it would go to the chevron's unstable neutral point wherever the
# spring's force still rises at the stop (L0 >= 68 mm or H <= 35 mm).
initial: {steady: [effector], guess: {effector.gripper.s: effector.gripper.s0 + 1e-5}}
