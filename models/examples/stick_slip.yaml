# Stick-slip friction, hard stops and a brake (Modelica's MassWithStopAndFriction and Brake).
# 1. A body on a spring, thrown at 5 m/s toward its lower stop: it bangs between its stops
#    (position reset to the stop, velocity to zero) and comes to rest stuck by friction.
# 2. A body pushed at 1 m/s, braked from 0.2 s on: it slides to rest and then stays
#    exactly at rest (the push is below the brake's static limit).
name: stick_slip
doc: Stick-slip friction with hard stops, and a mass braked to rest.

parameters:
  brake_time: {value: 200 ms, doc: time at which the brake is applied}
  push: {value: 5 N, doc: constant push on the braked body}

components:
  wall:   {type: Fixed, s0: -1.75 m}
  spring: {type: Spring, c: 500 N/m, s_rel0: 1 m}
  slider: {type: MassWithStopAndFriction, m: 1 kg, L: 1 m, smin: -0.9 m, smax: 0.9 m,
           F_prop: 1 N.s/m, F_Coulomb: 3 N, F_Stribeck: 5 N, fexp: 2 s/m, v0: -5 m/s}
  ground: {type: Fixed}
  body:   {type: Mass, m: 2 kg, v0: 1 m/s}
  brake:  {type: Brake, mu: 0.4, fn_max: 50 N}
  pedal:  {type: Step, height: 1, start_time: brake_time}
  pusher: {type: Force, F: push}

connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, slider.flange_a]
  - [ground.flange, brake.flange_a]
  - [brake.flange_b, body.flange_a]
  - [pedal.y, brake.f_normalized]
  - [pusher.flange, body.flange_b]

outputs:
  slider_friction: {expr: slider.f, unit: N, doc: "friction force on the slider, against its motion"}

metrics:
  slider_rest_position: {final: slider.s}
  slider_lowest: {min: slider.s}
  body_stop_position: {final: body.s}
  body_final_speed: {final: body.v}

simulation: {t_end: 2 s, dt: 1 ms, rtol: 1e-8, atol: 1e-10}
