# The robot of robot.yaml pushes a free mass through a soft buffer; a sensor on the
# buffer's compression triggers the reaction, and the robot brakes one dead time later.
name: robot_pushes_mass
parameters:
  dead_time: 70 ms
  buffer_stiffness: {value: 2000 N/m, positive: true}
subsystems:
  robot: {file: robot.yaml, parameters: {dead_time: dead_time}}
components:
  buffer: {type: SpringDamper, c: buffer_stiffness, d: 20 N.s/m}
  load: {type: Mass, m: 1 kg}
  rel: {type: RelativePositionSensor}
  sensor: {type: ThresholdSensor, threshold: -0.0015, direction: falling}
connections:
  - [robot.flange, buffer.flange_a, rel.flange_a]
  - [buffer.flange_b, load.flange_a, rel.flange_b]
  - [rel.s_rel, sensor.u]
  - [sensor.fired_at, robot.trigger]
outputs:
  push_force: {expr: -robot.flange.f, unit: N, doc: force pushing the flange back}
  compression: {expr: -rel.s_rel.u, unit: m}
metrics:
  detection_time: {event: sensor.fired}
  peak_push_force: {max: push_force}
  peak_push_after_detection: {max: push_force, after: sensor.fired}
  max_compression: {max: compression}
  load_speed_at_detection: {at_event: sensor.fired, of: load.v}
  load_final_velocity: {final: load.v}
simulation: {t_end: 0.6 s, dt: 1 ms}
