# The bi-stable end-effector (paper Section 3, Table V; conventions in docs/modelling.md). The gripper sits on a
# slider held by a chevron spring, eq. (10)-(11), with x = C1 at the forward end-stop and
# x = -C2 at the back end-stop. The spring's unbalanced perpendicular force presses the
# slider on its guide (friction mu). Same coordinates and sensor as the hydraulic one.
name: bistable
doc: gripper on a slider held by a bi-stable chevron spring
parameters:
  C1: {value: 23.5 mm, positive: true, typical: [5 mm, 100 mm], doc: neutral position to the forward end-stop}
  C2: {value: 23.5 mm, positive: true, typical: [5 mm, 100 mm], doc: neutral position to the back end-stop}
  H: {value: 0.05 m, positive: true, typical: [5 mm, 200 mm], doc: offset of the spring anchors from the guide (not in the paper)}
  L0: {value: 62 mm, positive: true, typical: [10 mm, 300 mm], doc: free length of the spring}
  k_b: {value: 490 N/m, positive: true, typical: [10 N/m, 100 kN/m], doc: stiffness of the spring}
  N: {value: 1, positive: true, doc: number of springs}
  mu: {value: 0.12, nonnegative: true, typical: [0, 1], doc: friction coefficient of the slider on its guide}
  v_s: {value: 1 mm/s, positive: true, doc: velocity scale of the regularised friction sign}
  m_t: {value: 0.048 kg, positive: true, doc: mass of the slider and gripper}
  k_fe: {value: 1e6 N/m, doc: forward end-stop stiffness}
  c_fe: {value: 200 N.s/m, doc: forward end-stop damping}
  k_be: {value: 1e6 N/m^1.5, doc: back end-stop stiffness}
  chi_be: {value: 3.5e6 N.s/m^2.5, doc: back end-stop damping}
  detection_stroke: {value: 1.5 mm, positive: true, doc: push-back at which the sensor fires}
components:
  gripper: {type: Mass, m: m_t}
  chevron: {type: ChevronSpring, N: N, k_b: k_b, L0: L0, H: H, x_offset: -C1}
  guide: {type: NormalForceFriction, mu: mu, v_s: v_s}
  forward_stop: {type: KelvinVoigtStop, k: k_fe, c: c_fe}
  back_stop: {type: HuntCrossleyContact, k: k_be, chi: chi_be, gap: C1 + C2}
  stroke_sensor: {type: RelativePositionSensor}
  sensor: {type: ThresholdSensor, threshold: -detection_stroke, direction: falling}
connections:
  - [chevron.flange_a, guide.flange_a, forward_stop.flange_b, back_stop.flange_a, stroke_sensor.flange_a]
  - [chevron.flange_b, gripper.flange_a, guide.flange_b, forward_stop.flange_a, back_stop.flange_b,
     stroke_sensor.flange_b]
  - [chevron.normal_force, guide.normal_force]
  - [stroke_sensor.s_rel, sensor.u]
expose:
  mount: chevron.flange_a
  tool: gripper.flange_b
  detect: sensor.fired_at
outputs:
  stroke: {expr: -stroke_sensor.s_rel.u, unit: m, doc: push-back of the gripper from its forward stop}
  slider_x: {expr: chevron.x, unit: m, doc: slider coordinate from the neutral position}
  gripper_velocity: {expr: gripper.v, unit: m/s}
