# Two masses on two mounts (the same file, used twice with different parameters).
name: two_masses
parameters:
  stiffness: 1000 N/m
components:
  ground: {type: Fixed}
  lower_mass: {type: Mass, m: 2 kg}
  upper_mass: {type: Mass, m: 0.5 kg, v0: 0.1 m/s}
subsystems:
  lower: {file: mount.yaml, parameters: {k: 4*stiffness, c: 10 N.s/m}}
  upper: {file: mount.yaml, parameters: {k: stiffness, damper.d: 1 N.s/m}}
connections:
  - [ground.flange, lower.base]
  - [lower.top, lower_mass.flange_a]
  - [lower_mass.flange_b, upper.base]
  - [upper.top, upper_mass.flange_a]
outputs:
  ground_force: -lower.base.f            # through the subsystem's exposed port
  stretch: upper_mass.s - lower_mass.s
metrics:
  peak_ground_force: {max: ground_force}
  peak_mount_force: {max: upper.force}   # an output of a subsystem
  max_stretch: {max: stretch}
  stretch_at_half_second: {at_time: 500 ms, of: stretch}
simulation: {t_end: 1.5 s, n_out: 1501}
