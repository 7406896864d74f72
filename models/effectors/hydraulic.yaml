# The hydraulic end-effector (paper Section 2, Table IV; conventions in docs/modelling.md). The gripper sits on
# the piston of the main cylinder, whose oil escapes through the orifice into the oil
# side of an auxiliary cylinder; a floating piston separates it from a gas charge that
# follows p V^k = p10 V_g0^k. Coordinates: the gripper's flange is at the robot flange's
# position when the gripper rests on its forward end-stop; it is pushed back by at most
# the stroke L onto the back end-stop. The impact sensor fires when the gripper has moved
# 1.5 mm back from the forward stop, relative to the flange.
name: hydraulic
doc: gripper on a hydraulic piston, orifice, gas-charged auxiliary cylinder
parameters:
  orifice_radius: {value: 8 mm, positive: true, typical: [1 mm, 20 mm], doc: radius R_o of the orifice}
  gas_preload: {value: 1000 Pa, positive: true, typical: [100 Pa, 1 MPa], doc: gas pressure p10 at the forward end-stop}
  V_g0: {value: 7.63e-5 m^3, positive: true, typical: [1e-6 m^3, 1e-3 m^3], doc: gas volume at the forward end-stop}
  R_p: {value: 20 mm, positive: true, typical: [5 mm, 100 mm], doc: radius of the main cylinder}
  L: {value: 23 mm, positive: true, typical: [5 mm, 100 mm], doc: stroke between the end-stops}
  m_t: {value: 0.048 kg, positive: true, doc: mass of the piston and gripper}
  k_fe: {value: 1e6 N/m, doc: forward end-stop stiffness}
  c_fe: {value: 200 N.s/m, doc: forward end-stop damping}
  k_be: {value: 1e6 N/m^1.5, doc: back end-stop stiffness}
  chi_be: {value: 3.5e6 N.s/m^2.5, doc: back end-stop damping}
  detection_stroke: {value: 1.5 mm, positive: true, doc: push-back at which the sensor fires}
components:
  gripper: {type: Mass, m: m_t}
  cylinder: {type: HydraulicCylinder, R_p: R_p}
  orifice: {type: Orifice, R_o: orifice_radius, rho: 864 kg/m^3, Cd: 1}
  gas: {type: AdiabaticGasChamber, p0: gas_preload, V0: V_g0, kappa: 1.4, V_stroke: pi * R_p**2 * L}
  piston_friction: {type: Friction, b: 0.5 N.s/m, d: 0 N}
  forward_stop: {type: KelvinVoigtStop, k: k_fe, c: c_fe}
  back_stop: {type: HuntCrossleyContact, k: k_be, chi: chi_be, gap: L}
  stroke_sensor: {type: RelativePositionSensor}
  sensor: {type: ThresholdSensor, threshold: -detection_stroke, direction: falling}
connections:
  - [cylinder.flange_b, gripper.flange_a]
  - [cylinder.port, orifice.port_a]
  - [orifice.port_b, gas.port]
  # housing side: piston friction, both end-stops and the sensor refer to the flange
  - [cylinder.flange_a, piston_friction.flange_a, forward_stop.flange_b, back_stop.flange_a,
     stroke_sensor.flange_a]
  - [gripper.flange_a, piston_friction.flange_b, forward_stop.flange_a, back_stop.flange_b,
     stroke_sensor.flange_b]
  - [stroke_sensor.s_rel, sensor.u]
expose:
  mount: cylinder.flange_a    # to the robot flange
  tool: gripper.flange_b      # the gripper's contact surface
  detect: sensor.fired_at     # time of the impact detection (s), to the robot's trigger
outputs:
  stroke: {expr: -stroke_sensor.s_rel.u, unit: m, doc: push-back of the gripper from its forward stop}
  gas_pressure: {expr: gas.port.p, unit: Pa, doc: pressure p_1 in the gas chamber}
  oil_pressure: {expr: cylinder.port.p, unit: Pa, doc: pressure p_1 + dp in the main cylinder}
  gripper_velocity: {expr: gripper.v, unit: m/s}
  orifice_power: {expr: orifice.dp * orifice.q, unit: W, doc: power dissipated in the orifice (dp q >= 0)}
