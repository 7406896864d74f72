# A spring and a damper in parallel between two flanges; used as a subsystem.
name: mount
parameters:
  k: {value: 1000 N/m, doc: stiffness}
  c: {value: 5 N.s/m, doc: damping coefficient}
components:
  spring: {type: Spring, c: k}
  damper: {type: Damper, d: c}
connections:
  - [spring.flange_a, damper.flange_a]
  - [spring.flange_b, damper.flange_b]
expose:
  base: spring.flange_a
  top: spring.flange_b
outputs:
  force: spring.f + damper.f          # force transmitted through the mount [N]
