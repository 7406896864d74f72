"""Quick start: a compliant robot carries a gripper on a spring into a free object and
brakes when a sensor on the spring's deflection fires.

The gripper (0.5 kg on 2000 N/m) hits the object (0.5 kg, 0.2 m ahead) through a
Hunt-Crossley contact at about 0.30 s; the sensor fires when the spring is compressed
5 mm (the drive's acceleration alone compresses it 2.7 mm at most, so only the impact
trips it), and the drive brakes one dead time later. Builds the system from the Python
API, compiles it once, simulates two dead times on the same compiled model (parameters
stay symbolic: no recompilation) and saves a plot.

    python examples/quickstart.py [OUT.png]
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import cedecouple as cd  # noqa: E402
from cedecouple.library import (Damper, HuntCrossleyContact, Mass,  # noqa: E402
                                RelativePositionSensor, Spring, ThresholdSensor, TrapezoidalDrive)


def build() -> cd.System:
    s = cd.System("quickstart", doc="robot slider -> k_r, c_r -> flange mass -> spring -> gripper "
                  "-> contact -> object")
    dead_time = s.parameter("dead_time", 0.07, unit="s", doc="reaction dead time")
    s.add("drive", TrapezoidalDrive(a=5.0, d=9.0, v_cruise=1.0, dead_time=dead_time))
    s.add("k_r", Spring(c=2.19e5))
    s.add("c_r", Damper(d=64.7))
    s.add("flange", Mass(m=5.2))
    s.add("spring", Spring(c=2000.0))
    s.add("gripper", Mass(m=0.5))
    s.add("contact", HuntCrossleyContact())
    s.add("object", Mass(m=0.5, s0=0.2))
    s.add("deflection", RelativePositionSensor())
    s.add("sensor", ThresholdSensor(threshold=-0.005, direction="falling"))
    for a, b in [("drive.flange", "k_r.flange_a"), ("drive.flange", "c_r.flange_a"),
                 ("k_r.flange_b", "flange.flange_a"), ("c_r.flange_b", "flange.flange_a"),
                 ("flange.flange_b", "spring.flange_a"), ("spring.flange_b", "gripper.flange_a"),
                 ("gripper.flange_b", "contact.flange_a"), ("contact.flange_b", "object.flange_a"),
                 ("flange.flange_b", "deflection.flange_a"), ("gripper.flange_a", "deflection.flange_b"),
                 ("deflection.s_rel", "sensor.u"), ("sensor.fired_at", "drive.trigger")]:
        s.connect(a, b)
    return s


def main(out="quickstart.png"):
    model = build().compile()
    print(model)
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for dt in (0.07, 0.01):
        r = model.simulate(params={"dead_time": dt}, t_end=0.6, n_out=1201,
                           metrics={"peak_contact": {"max": "contact.F"}, "v_object": {"final": "object.v"}})
        print(f"dead time {dt * 1e3:.0f} ms: sensor fired at {r.events['sensor.fired']:.4f} s, "
              f"peak contact force {r.metrics['peak_contact']:.1f} N, object leaves at "
              f"{r.metrics['v_object']:.3f} m/s; {r.stats['nsteps']} steps in "
              f"{r.stats['wall_time'] * 1e3:.1f} ms")
        ax[0].plot(r.t, r["flange.v"], label=f"flange, DT = {dt * 1e3:.0f} ms")
        ax[0].plot(r.t, r["object.v"], "--", label=f"object, DT = {dt * 1e3:.0f} ms")
        ax[1].plot(r.t, r["contact.F"], label=f"DT = {dt * 1e3:.0f} ms")
    ax[0].set_ylabel("velocity [m/s]")
    ax[1].set_ylabel("contact force [N]")
    ax[1].set_xlabel("time [s]")
    for a in ax:
        a.grid(True)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
