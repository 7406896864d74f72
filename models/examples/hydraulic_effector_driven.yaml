# The hydraulic end-effector of the paper and the small object it hits, without the robot:
# the motion of the mount (the robot flange) is given by two inputs, its position and its
# velocity, so that another tool's robot model can drive it (docs/fmu.md). The output
# flange_force is the force of the end-effector on the mount, as in
# models/paper/hydraulic_small_object.yaml.
name: hydraulic_effector_driven
doc: hydraulic end-effector and a small object, driven by the motion of its mount
parameters:
  orifice_radius: {value: 8 mm, positive: true, doc: orifice radius R_o}
  gas_preload: {value: 1000 Pa, positive: true, doc: gas pressure p10 at the forward end-stop}
inputs:
  mount_s: {start: 0 m, doc: position of the mount (robot flange)}
  mount_v: {start: 0 m/s, doc: velocity of the mount (robot flange)}
subsystems:
  effector: {file: ../effectors/hydraulic.yaml, parameters: {orifice_radius: orifice_radius, gas_preload: gas_preload, k_fe: 1e6 N/m, c_fe: 200 N.s/m, k_be: 1e6 N/m^1.5, chi_be: 3.5e6 N.s/m^2.5}}
components:
  mount: {type: PrescribedMotion}
  object: {type: Mass, m: 0.246 kg, s0: 0.2 m}
  contact: {type: HuntCrossleyContact, k: 0.6e6 N/m^1.5, chi: 1.35e6 N.s/m^2.5}
connections:
  - [mount_s, mount.s]
  - [mount_v, mount.v]
  - [mount.flange, effector.mount]
  - [effector.tool, contact.flange_a]
  - [contact.flange_b, object.flange_a]
outputs:
  flange_force: {expr: mount.flange.f, unit: N, doc: force of the end-effector on the mount (+x pulls it forward)}
  push_force: {expr: -flange_force, unit: N, doc: "force on the mount, positive when it pushes the mount back"}
  object_velocity: {expr: object.v, unit: m/s}
metrics:
  detection_time: {event: effector.sensor.fired}
  peak_push_force: {max: push_force}
  max_stroke: {max: effector.stroke}
  object_final_velocity: {final: object.v}
simulation: {t_end: 0.55 s, dt: 0.5 ms, rtol: 1e-8, atol: 1e-10}
# Starts at static equilibrium as the paper models do (docs/yaml.md, Initialization): the
# gripper at rest on its forward stop, the gas volume following the gripper's position.
initial:
  steady: [effector.gripper]
  free: [effector.gas.V]
  equations: ["effector.gas.V = effector.V_g0 + pi * effector.R_p**2 * effector.stroke_sensor.s_rel.u"]
