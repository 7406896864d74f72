"""The hydraulic end-effector on the compliant robot, from the Python modelling API.

Builds the paper's hydraulic end-effector (piston, orifice, adiabatic gas chamber,
end-stops, piston friction, impact sensor) as a subsystem, mounts it on the 1-DOF
compliant robot (trapezoidal drive, k_r, c_r, flange mass m_r), and simulates the impact
on a small free object with a 70 ms reaction dead time (paper Figs. 4 and 5, parameters
from docs/modelling.md). Writes a plot of the velocities, the force on the robot flange
(positive when it pushes the robot back) and the gas pressure.

    python examples/hydraulic_effector.py [OUT.png]
"""

from __future__ import annotations

import math
import sys

import cedecouple as cd
from cedecouple.library import (AdiabaticGasChamber, Damper, Friction, HuntCrossleyContact,
                                HydraulicCylinder, KelvinVoigtStop, Mass, Orifice,
                                RelativePositionSensor, Spring, ThresholdSensor, TrapezoidalDrive)


def robot(a=5.0, d=9.0, v_cruise=1.0) -> cd.System:
    """Slider driven by the trapezoidal profile, k_r and c_r in parallel, flange mass m_r.

    Ports: ``flange`` (the robot flange) and ``trigger`` (the drive's trigger input)."""
    s = cd.System("robot")
    dead_time = s.parameter("dead_time", 0.07, unit="s", doc="reaction dead time")
    s.add("drive", TrapezoidalDrive(a=a, d=d, v_cruise=v_cruise, dead_time=dead_time))
    s.add("k_r", Spring(c=2.19e5))
    s.add("c_r", Damper(d=64.7))
    s.add("mass", Mass(m=5.2))
    for a_, b_ in [("drive.flange", "k_r.flange_a"), ("drive.flange", "c_r.flange_a"),
                   ("k_r.flange_b", "mass.flange_a"), ("c_r.flange_b", "mass.flange_a")]:
        s.connect(a_, b_)
    s.expose("flange", "mass.flange_b")
    s.expose("trigger", "drive.trigger")
    return s


def add_gripper_stops_and_sensor(s: cd.System, housing: str, stroke: float) -> None:
    """What both end-effectors share: the gripper, the forward Kelvin-Voigt end-stop, the
    back Hunt-Crossley end-stop ``stroke`` [m] behind it, the impact sensor (1.5 mm of
    push-back relative to the housing), and the ports mount / tool / detect.

    ``housing`` is the port on the robot-flange side."""
    s.add("gripper", Mass(m=0.048))
    s.add("forward_stop", KelvinVoigtStop(k=1e6, c=200.0))
    s.add("back_stop", HuntCrossleyContact(k=1e6, chi=3.5e6, gap=stroke))
    s.add("stroke", RelativePositionSensor())
    s.add("sensor", ThresholdSensor(threshold=-0.0015, direction="falling"))
    for a_, b_ in [
        # forward stop: the gripper (-x side) meets the housing (+x side) at x_t = x_r
        ("gripper.flange_a", "forward_stop.flange_a"), (housing, "forward_stop.flange_b"),
        # back stop: the housing (-x side) meets the gripper after a push-back of `stroke`
        (housing, "back_stop.flange_a"), ("gripper.flange_a", "back_stop.flange_b"),
        (housing, "stroke.flange_a"), ("gripper.flange_a", "stroke.flange_b"),
        ("stroke.s_rel", "sensor.u"),
    ]:
        s.connect(a_, b_)
    s.expose("mount", housing)
    s.expose("tool", "gripper.flange_b")
    s.expose("detect", "sensor.fired_at")


def hydraulic_effector() -> cd.System:
    """Gripper on a piston; oil through an orifice into a gas-charged chamber.

    Ports: ``mount`` (housing, to the robot flange), ``tool`` (gripper front),
    ``detect`` (time the impact sensor fired)."""
    s = cd.System("hydraulic")
    R_o = s.parameter("orifice_radius", 0.008, unit="m", doc="orifice radius", positive=True)
    p0 = s.parameter("gas_preload", 1000.0, unit="Pa", doc="gas pressure at the forward stop",
                     positive=True)
    R_p, L = 0.020, 0.023
    s.add("cylinder", HydraulicCylinder(R_p=R_p))
    add_gripper_stops_and_sensor(s, "cylinder.flange_a", stroke=L)
    s.add("orifice", Orifice(R_o=R_o, rho=864.0, Cd=1.0))
    s.add("gas", AdiabaticGasChamber(p0=p0, V0=7.63e-5, kappa=1.4, V_stroke=math.pi * R_p ** 2 * L))
    s.add("friction", Friction(b=0.5, d=0.0))
    for a_, b_ in [
        ("cylinder.flange_b", "gripper.flange_a"),
        ("cylinder.port", "orifice.port_a"), ("orifice.port_b", "gas.port"),
        ("cylinder.flange_a", "friction.flange_a"), ("friction.flange_b", "gripper.flange_a"),
    ]:
        s.connect(a_, b_)
    return s


def small_object_scenario(effector: cd.System, dead_time=0.07) -> cd.System:
    """The effector on the robot hits a free 0.246 kg object 0.2 m ahead (Tables I-III)."""
    s = cd.System("small_object")
    dt = s.parameter("dead_time", dead_time, unit="s", doc="reaction dead time")
    s.add("robot", robot(a=5.0, d=9.0, v_cruise=1.0), params={"dead_time": dt})
    s.add("effector", effector)
    s.add("object", Mass(m=0.246, s0=0.2))
    s.add("contact", HuntCrossleyContact(k=0.6e6, chi=1.35e6))
    s.connect("robot.flange", "effector.mount")
    s.connect("effector.detect", "robot.trigger")
    s.connect("effector.tool", "contact.flange_a")
    s.connect("contact.flange_b", "object.flange_a")
    return s


def plot_impact(r, third, third_label, title, out):
    """Velocities, force on the flange (push positive) and one more trace, to ``out``.

    third: a function of the Result giving the third panel's trace."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_det = r.events["effector.sensor.fired"]
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 8))
    for name, label in [("robot.drive.flange.v", "commanded slider"), ("robot.mass.v", "robot flange"),
                        ("effector.gripper.v", "gripper"), ("object.v", "object")]:
        ax[0].plot(r.t, r[name], label=label)
    ax[0].set_ylabel("velocity [m/s]")
    ax[1].plot(r.t, -r["robot.mass.flange_b.f"])
    ax[1].set_ylabel("force on flange [N]\n(push positive)")
    ax[2].plot(r.t, third(r))
    ax[2].set_ylabel(third_label)
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.grid(True)
        if t_det is not None:
            a.axvline(t_det, color="0.6", lw=0.8, ls=":")
    ax[0].legend(fontsize=8)
    ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(f"wrote {out}")


def main(out="hydraulic_effector.png"):
    model = small_object_scenario(hydraulic_effector()).compile()
    print(model)
    # the settings of the YAML model (models/paper/*_small_object.yaml), so that the figures
    # printed here are the ones `cedecouple simulate` prints for it
    # extrema of the continuous trajectory (located between the samples), as the YAML
    # model's metrics; the flange force: the effector's on the flange, the push negative
    peaks = {"f_min": {"min": "robot.mass.flange_b.f"}, "f_max": {"max": "robot.mass.flange_b.f"},
             "gas": {"max": "effector.gas.port.p"}}
    r = model.simulate(t_end=0.55, dt=5e-4, rtol=1e-8, atol=1e-10, metrics=peaks)
    print(f"impact detected at {r.events['effector.sensor.fired']:.4f} s; {r.stats['nsteps']} "
          f"steps, {r.stats['wall_time'] * 1e3:.0f} ms")
    m = r.metrics
    print(f"peak push {max(0.0, -m['f_min']):.1f} N, peak pull {max(0.0, m['f_max']):.1f} N, "
          f"object final velocity {r['object.v'][-1]:.3f} m/s, "
          f"peak gas pressure {m['gas'] / 1e3:.1f} kPa")
    plot_impact(r, lambda r: r["effector.gas.port.p"] / 1e3, "gas pressure [kPa]",
                "hydraulic end-effector, small object, DT = 70 ms", out)


if __name__ == "__main__":
    main(*sys.argv[1:])
