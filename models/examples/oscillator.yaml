# A mass on a spring and a damper, released from 10 mm: the smallest complete system.
name: oscillator
doc: Mass-spring-damper released from rest at 10 mm.

parameters:
  stiffness: 400 N/m
  mass: {value: 1 kg, min: 0.01 kg, doc: moving mass}
  release: {value: 10 mm, doc: initial position of the mass}

components:
  wall:   {type: Fixed}
  spring: {type: Spring, c: stiffness}
  damper: {type: Damper, d: 2 N.s/m}
  body:   {type: Mass, m: mass, s0: release}

connections:
  - [wall.flange, spring.flange_a, damper.flange_a]   # three ports joined in one node
  - [spring.flange_b, body.flange_a]
  - [damper.flange_b, body.flange_a]

outputs:
  wall_force: {expr: -wall.flange.f, unit: N, doc: "force on the wall, positive in +x"}
  energy: 0.5 * body.m * body.v**2 + 0.5 * spring.c * spring.flange_b.s**2

metrics:
  peak_wall_force: {max: wall_force}
  lowest_position: {min: body.s}
  final_position: {final: body.s}
  energy_left: {final: energy}
  early_peak_speed: {max: body.v, window: [0, 300 ms]}   # the first swing back (t = 0.23 s)

simulation: {t_end: 2 s, dt: 1 ms, rtol: 1e-8, atol: 1e-10}
