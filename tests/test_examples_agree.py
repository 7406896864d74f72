"""The figures the effector examples print (models built in Python) agree with the YAML
models' metrics run with the same settings."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import cedecouple as cd

ROOT = Path(__file__).resolve().parents[1]


def _run_example(name, cwd):
    done = subprocess.run([sys.executable, str(ROOT / "examples" / f"{name}.py"), str(cwd / "out.png")],
                          capture_output=True, text=True, timeout=300, cwd=cwd,
                          env=dict(os.environ, MPLBACKEND="Agg"))
    assert done.returncode == 0, done.stderr
    return done.stdout


@pytest.fixture(scope="module")
def yaml_metrics():
    return {name: cd.load(ROOT / "models" / "paper" / f"{name}.yaml").compile().simulate().metrics
            for name in ("hydraulic_small_object", "bistable_small_object")}


def test_the_hydraulic_example_prints_the_yaml_models_figures(tmp_path, yaml_metrics):
    out = _run_example("hydraulic_effector", tmp_path)
    m = yaml_metrics["hydraulic_small_object"]
    assert f"impact detected at {m['detection_time']:.4f} s" in out
    assert (f"peak push {m['peak_push_force']:.1f} N, peak pull {m['peak_pull_force']:.1f} N, "
            f"object final velocity {m['object_final_velocity']:.3f} m/s, "
            f"peak gas pressure {m['peak_gas_pressure'] / 1e3:.1f} kPa") in out


def test_the_bistable_example_prints_the_yaml_models_figures(tmp_path, yaml_metrics):
    out = _run_example("bistable_effector", tmp_path)
    m = yaml_metrics["bistable_small_object"]
    assert f"impact detected at {m['detection_time']:.4f} s" in out
    assert (f"peak push {m['peak_push_force']:.1f} N, peak pull {m['peak_pull_force']:.1f} N, "
            f"max stroke {m['max_stroke'] * 1e3:.1f} mm, "
            f"object final velocity {m['object_final_velocity']:.3f} m/s") in out


def test_on_the_same_grid_the_python_and_yaml_models_agree_closely(yaml_metrics):
    # the same equations assembled in another order: the integrator's steps differ, so the
    # located extrema agree to the integration tolerance, not bitwise
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import hydraulic_effector as ex
    finally:
        sys.path.pop(0)
    model = ex.small_object_scenario(ex.hydraulic_effector()).compile()
    peaks = {"f_min": {"min": "robot.mass.flange_b.f"}, "f_max": {"max": "robot.mass.flange_b.f"}}
    r = model.simulate(t_end=0.55, dt=5e-4, rtol=1e-8, atol=1e-10, metrics=peaks)
    m = yaml_metrics["hydraulic_small_object"]
    assert r.events["effector.sensor.fired"] == pytest.approx(m["detection_time"], rel=1e-7)
    assert -r.metrics["f_min"] == pytest.approx(m["peak_push_force"], rel=1e-5)
    assert r.metrics["f_max"] == pytest.approx(m["peak_pull_force"], rel=1e-4)
    assert r["object.v"][-1] == pytest.approx(m["object_final_velocity"], rel=1e-6)


def test_the_quickstart_sensor_fires_on_the_impact(tmp_path):
    """examples/quickstart.py is a collision: its sensor fired at 27 ms, from the drive's
    acceleration alone (no impact in the model), with either dead time. Now the gripper
    touches the object first and the sensor fires after that, on the impact."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("quickstart", ROOT / "examples" / "quickstart.py")
    qs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(qs)
    r = qs.build().compile().simulate(t_end=0.6, n_out=1201, metrics={
        "touch": {"max": "contact.d", "window": [0, 0.29]}, "lag": {"min": "deflection.s_rel.u"}})
    t_touch = 0.2 + (0.2 - 0.1) / 1.0  # at 1 m/s from t = 0.2 s, 0.1 m of the 0.2 m done by then
    assert r.metrics["touch"] < 0 and r.metrics["lag"] < -0.005
    assert t_touch < r.events["sensor.fired"] < t_touch + 0.02
    out = _run_example("quickstart", tmp_path)
    assert f"sensor fired at {r.events['sensor.fired']:.4f} s" in out
