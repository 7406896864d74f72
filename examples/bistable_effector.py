"""The bi-stable (chevron spring) end-effector on the compliant robot, from the Python API.

Builds the paper's bi-stable end-effector (Section 3, Table V): the gripper slides on a
guide in the housing, held by a chevron spring that is bi-stable about its neutral
position; Coulomb friction on the guide proportional to the spring's unbalanced
perpendicular force; a forward end-stop (Kelvin-Voigt), a back end-stop (Hunt-Crossley)
after the stroke C = 47 mm, and the impact sensor 1.5 mm behind the forward stop. It
mounts the effector on the same compliant robot as ``hydraulic_effector.py`` and
simulates the impact on a small free object with a 70 ms dead time (paper Fig. 6).

Geometry (docs/modelling.md): the slider coordinate x is measured from the spring's neutral
position; x = C1 = 23.5 mm on the forward stop, x = -C2 = -23.5 mm on the back stop. The
gripper sits at the robot flange position on its forward stop, so the neutral point is
23.5 mm behind the flange: ``x_offset = -0.0235``.

    python examples/bistable_effector.py [OUT.png]
"""

from __future__ import annotations

import os
import sys

import cedecouple as cd
from cedecouple.library import ChevronSpring, NormalForceFriction

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from hydraulic_effector import (add_gripper_stops_and_sensor, plot_impact,  # noqa: E402
                                small_object_scenario)

C1 = C2 = 0.0235   # forward and back half-strokes from the neutral position [m]
C = C1 + C2        # stroke between the stops [m]


def bistable_effector() -> cd.System:
    """Gripper on a chevron-spring slider with guide friction and two end-stops.

    Ports: ``mount`` (housing, to the robot flange), ``tool`` (gripper front),
    ``detect`` (time the impact sensor fired)."""
    s = cd.System("bistable")
    s.add("chevron", ChevronSpring(N=1.0, k_b=490.0, L0=0.062, H=0.05, x_offset=-C1))
    add_gripper_stops_and_sensor(s, "chevron.flange_a", stroke=C)
    s.add("friction", NormalForceFriction(mu=0.12))
    for a_, b_ in [
        ("chevron.flange_b", "gripper.flange_a"),
        ("chevron.flange_a", "friction.flange_a"), ("friction.flange_b", "gripper.flange_a"),
        ("chevron.normal_force", "friction.normal_force"),
    ]:
        s.connect(a_, b_)
    return s


def main(out="bistable_effector.png"):
    model = small_object_scenario(bistable_effector()).compile()
    print(model)
    # the settings of the YAML model (models/paper/*_small_object.yaml), so that the figures
    # printed here are the ones `cedecouple simulate` prints for it
    # extrema of the continuous trajectory (located between the samples), as the YAML
    # model's metrics
    peaks = {"f_min": {"min": "robot.mass.flange_b.f"}, "f_max": {"max": "robot.mass.flange_b.f"},
             "stroke": {"min": "effector.stroke.s_rel.u"}}
    r = model.simulate(t_end=0.55, dt=5e-4, rtol=1e-8, atol=1e-10, metrics=peaks)
    print(f"impact detected at {r.events['effector.sensor.fired']:.4f} s; {r.stats['nsteps']} "
          f"steps, {r.stats['wall_time'] * 1e3:.0f} ms")
    m = r.metrics
    print(f"peak push {max(0.0, -m['f_min']):.1f} N, peak pull {max(0.0, m['f_max']):.1f} N, "
          f"max stroke {-m['stroke'] * 1e3:.1f} mm, "
          f"object final velocity {r['object.v'][-1]:.3f} m/s")
    plot_impact(r, lambda r: -r["effector.stroke.s_rel.u"] * 1e3, "push-back of the gripper [mm]",
                "bi-stable end-effector, small object, DT = 70 ms", out)


if __name__ == "__main__":
    main(*sys.argv[1:])
