"""The paper's qualitative claims, each judged on the eight simulations.

Every claim of the paper's Sections 4 and 5, conclusions and abstract is a function of
the runs (:class:`Runs`) that returns its verdict and the evidence, with the numbers
computed from the runs: located extrema of the continuous trajectory
(:func:`cedecouple.simulate.extrema.located_extremum`), event times, metrics and
integrals, so no number depends on the output grid. The verdict follows from the numbers
(a claim that the numbers contradict is reported as not supported, whatever it said
before). ``examples/reproduce_paper.py --doc`` writes the tables of
``docs/paper-reproduction.md`` from :func:`claim_rows`; ``tests/test_paper_doc.py``
checks that the document says what the runs say.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cedecouple.analysis.metrics import evaluate_metric, parse_metric
from cedecouple.simulate.extrema import located_extremum
from cedecouple.simulate.trajectory_points import watched

HS, BS, HO, BO = ("hydraulic_small_object", "bistable_small_object", "hydraulic_fixed_obstacle",
                  "bistable_fixed_obstacle")
SENSOR = "effector.sensor.fired"
#: variables whose extrema the claims locate (integrated along once per run)
LOCATED = ("push_force", "flange_force", "gripper_velocity", "flange_velocity", "contact.F",
           "effector.back_stop.F", "effector.forward_stop.F", "gas_pressure", "object_velocity",
           "slider_x")
SUPPORTED, NOT_SUPPORTED, PARTLY = "supported", "**not supported**", "partly"


def verdict(ok: bool) -> str:
    return SUPPORTED if ok else NOT_SUPPORTED


def cmp(a: float, b: float) -> str:
    """The relation of two numbers as a sign: ``">"``, ``"<"`` or ``"="``."""
    return ">" if a > b else "<" if a < b else "="


class Runs:
    """The eight runs by (model, dead time [ms]), with the reductions the claims use."""

    def __init__(self, results):
        self.results = {(name, int(round(dt * 1e3))): r for (name, dt), r in results.items()}
        for r in self.results.values():
            watched(r, located=tuple(v for v in LOCATED if v in r))

    def __call__(self, name: str, dt_ms: int):
        return self.results[(name, dt_ms)]

    def metric(self, name, dt_ms, metric) -> float:
        return float(self(name, dt_ms).metrics[metric])

    def t_det(self, name, dt_ms) -> float:
        return float(self(name, dt_ms).events[SENSOR])

    def peak(self, name, dt_ms, var, window=None, sense=1.0):
        """The located extremum (value, time) of ``var`` over ``window`` [s] (default:
        the run); ``sense`` -1 for the minimum."""
        r = self(name, dt_ms)
        t0, t1 = window if window is not None else (r.t[0], r.t[-1])
        return located_extremum(r, var, sense, (max(t0, r.t[0]), min(t1, r.t[-1])))

    def after(self, name, dt_ms, delay=0.0):
        """The window from ``delay`` [s] after the detection to the end."""
        return (self.t_det(name, dt_ms) + delay, float(self(name, dt_ms).t[-1]))

    def integral(self, name, dt_ms, var, window) -> float:
        spec = {"integral": var, "window": list(window)}
        return evaluate_metric(parse_metric("integral", spec), self(name, dt_ms))

    def episodes(self, name, dt_ms, var, threshold=1e-3) -> list[float]:
        """Start times [s] of the episodes with ``var > threshold`` (on every point of the
        result: output samples and both sides of each event and switch)."""
        r = self(name, dt_ms)
        on = np.asarray(r[var]) > threshold
        starts = np.flatnonzero(on[1:] & ~on[:-1]) + 1
        return ([float(r.t[0])] if on[0] else []) + [float(r.t[k]) for k in starts]

    def contact_start(self, name, dt_ms, t_first) -> float:
        """When the gripper-object contact episode whose first point is at ``t_first`` [s]
        began: where the penetration contact.d rises through zero, interpolated linearly
        between the points around it (the episode's first point is up to one output
        interval late: 0.3210 s on the 0.5 ms grid for a contact from 0.32094 s)."""
        r = self(name, dt_ms)
        d = np.asarray(r["contact.d"])
        before = np.flatnonzero((r.t < t_first) & (d < 0))
        if before.size == 0:
            return t_first
        return self.first_crossing(name, dt_ms, d, float(r.t[before[-1]]), falling=False)

    def first_crossing(self, name, dt_ms, values, t0, falling=True) -> float:
        """First time [s] after ``t0`` at which ``values`` (on the result's points) crosses
        zero (downwards with ``falling``), interpolated linearly between the points."""
        r = self(name, dt_ms)
        v = np.asarray(values) * (1.0 if falling else -1.0)
        k = np.flatnonzero((r.t[:-1] >= t0) & (v[:-1] > 0) & (v[1:] <= 0))
        if k.size == 0:
            return float("nan")
        k = int(k[0])
        return float(r.t[k] + (r.t[k + 1] - r.t[k]) * v[k] / (v[k] - v[k + 1]))

    def param(self, name, dt_ms, key) -> float:
        return float(self(name, dt_ms).parameters[key])


@dataclass(frozen=True)
class Claim:
    """One row of a verdict table: number, section, the paper's claim, our verdict and
    the evidence (Markdown)."""

    number: int
    section: str
    text: str
    verdict: str
    evidence: str


CLAIMS = []  # (number, section, text, function of Runs -> (verdict, evidence))


def claim(number: int, section: str, text: str):
    def register(fn):
        CLAIMS.append((number, section, text, fn))
        return fn
    return register


def claim_rows(runs: Runs) -> list[Claim]:
    """Every claim judged on ``runs``, in the paper's order."""
    out, verdicts = [], {}
    for number, section, text, fn in sorted(CLAIMS, key=lambda c: c[0]):
        v, evidence = fn(runs, verdicts)
        verdicts[number] = v
        out.append(Claim(number, section, text, v, evidence))
    return out


def markdown_table(rows: list[Claim], section: str) -> str:
    lines = ["| # | claim (paper) | verdict | evidence |", "|---|---|---|---|"]
    lines += [f"| {c.number} | {c.text} | {c.verdict} | {c.evidence} |" for c in rows if c.section == section]
    return "\n".join(lines) + "\n"




def fig(number: int) -> str:
    """The file tag of the paper's figure ``number`` as reproduce_paper.py writes it."""
    return f"fig{number:02d}"


def relative_velocity(R, name, dt_ms):
    r = R(name, dt_ms)
    return np.asarray(r["flange_velocity"]) - np.asarray(r["gripper_velocity"])


# ------------------------------------------------------------------ Section 4: small object

@claim(1, "4", "The flange and gripper velocities show vibrations due to the robot's compliance (Fig. 4a).")
def _vibrations(R, _):
    vc, ac = R.param(HS, 70, "robot.v_c"), R.param(HS, 70, "robot.a_c")
    cruise = (vc / ac, R.t_det(HS, 70) - 0.005)
    lo, hi = (R.peak(HS, 70, "flange_velocity", cruise, s).value for s in (-1, 1))
    glo, ghi = (R.peak(HS, 70, "gripper_velocity", cruise, s).value for s in (-1, 1))
    return verdict(max(hi - vc, vc - lo) > 0.01 * vc), (
        f"during the cruise before the impact the flange velocity oscillates between {lo:.3f} and "
        f"{hi:.3f} m/s about the commanded {vc:g} m/s, the gripper's between {glo:.3f} and {ghi:.3f} m/s "
        f"({fig(4)}).")


@claim(2, "4", "The collision drastically reduces the gripper's velocity and increases the object's; "
               "they move together afterwards.")
def _collision(R, _):
    t = R.t_det(HS, 70)
    w = (t - 0.005, t + 0.01)
    g = R.peak(HS, 70, "gripper_velocity", w, -1).value
    obj = R.peak(HS, 70, "object_velocity", w).value
    n = len(R.episodes(HS, 70, "contact.F"))
    return verdict(g < 0.5 * R.param(HS, 70, "robot.v_c") and obj > 0 and n == 1), (
        f"within 10 ms of the impact the gripper slows to {g:.3f} m/s and the object reaches {obj:.3f} m/s; "
        f"{'a single gripper-object contact episode' if n == 1 else f'{n} gripper-object contact episodes'} "
        f"in the whole run ({fig(4)}).")


@claim(3, "4", "Oil flows to the auxiliary cylinder while the flange is faster than the gripper; "
               "the pressure drop reduces the relative velocity.")
def _oil_flow(R, _):
    r, pk = R(HS, 70), R.peak(HS, 70, "gas_pressure")
    p0 = float(r["gas_pressure"][0])
    during = (r.t > R.t_det(HS, 70)) & (r.t < pk.time - 1e-3)
    faster = bool(np.all(relative_velocity(R, HS, 70)[during] > 0))
    return verdict(pk.value > 1.1 * p0 and faster), (
        f"the gas pressure rises from {p0 / 1e3:.3f} to {pk.value / 1e3:.3f} kPa while "
        f"v_flange {'>' if faster else 'is not always >'} v_gripper ({fig(5)}).")


@claim(4, "4", "With DT = 70 ms the end-effector and the object end faster than the impact velocity V_c.")
def _faster_object(R, _):
    v, vc = R.metric(HS, 70, "object_final_velocity"), R.param(HS, 70, "robot.v_c")
    return verdict(v > vc), f"v_obj = {v:.3f} m/s {cmp(v, vc)} V_c = {vc:g} m/s."


@claim(5, "4", "Fig. 4b has two main peaks: the collision with the object (push), then the collision with "
               "the forward end-stop, which pulls the robot.")
def _two_peaks(R, _):
    t = R.t_det(HS, 70)
    push, pull = R.peak(HS, 70, "push_force"), R.peak(HS, 70, "flange_force")
    stop = R.peak(HS, 70, "effector.forward_stop.F", R.after(HS, 70))
    ok = push.time - t < 0.02 < pull.time - t and abs(stop.time - pull.time) < 1e-3
    which = "larger" if pull.value > push.value else "smaller"
    return verdict(ok), (
        f"push peak {push.value:.2f} N at the impact (t = {push.time:.4f} s); pull peak {pull.value:.2f} N at "
        f"t = {pull.time:.4f} s, when the gripper returns onto the forward stop (the stop's force peaks at "
        f"{stop.time:.4f} s). In our model the pull peak is the {which} of the two "
        f"({pull.value / push.value:.2f} times the push peak); the paper gives no magnitudes ({fig(4)}).")


@claim(6, "4", "The gas pressure peaks when the relative velocity of end-effector and robot becomes zero, "
               "then the gas expands as the flow reverses (Fig. 5).")
def _pressure_peak(R, _):
    found = {}
    for dt in (70, 10):
        pk = R.peak(HS, dt, "gas_pressure")
        found[dt] = (pk.time, R.first_crossing(HS, dt, relative_velocity(R, HS, dt), R.t_det(HS, dt)))
    ok = all(abs(a - b) < 1e-3 for a, b in found.values())
    (p70, z70), (p10, z10) = found[70], found[10]
    return verdict(ok), (
        f"peak at t = {p70:.4f} s; the relative velocity v_flange - v_gripper changes sign at {z70:.4f} s; "
        f"with 10 ms at {p10:.4f} s and {z10:.4f} s ({fig(5)}).")


@claim(7, "4", "Bi-stable, 70 ms: the gripper's velocity is drastically reduced, gripper and object move "
               "separately, the gripper moves back, crosses the neutral position and hits the back end-stop "
               "(Fig. 6a).")
def _bistable_back_stop(R, _):
    x, c2 = R.metric(BS, 70, "min_slider_x"), R.param(BS, 70, "effector.C2")
    back = R.peak(BS, 70, "effector.back_stop.F").value
    n = len(R.episodes(BS, 70, "contact.F"))
    return verdict(x < -c2 and back > 0 and n > 1), (
        f"min x = {x * 1e3:.2f} mm, past the back stop at {-c2 * 1e3:.1f} mm (back-stop force up to "
        f"{back:.1f} N); {n} separate gripper-object contact episodes ({fig(6)}).")


@claim(8, "4", "After bouncing on the back stop the gripper hits the object again, several bounces follow, "
               "and the object's final velocity is much larger than V_c.")
def _bounces(R, _):
    v, vc = R.metric(BS, 70, "object_final_velocity"), R.param(BS, 70, "robot.v_c")
    n = len(R.episodes(BS, 70, "contact.F"))
    pct = 100 * (v / vc - 1)
    v_ = NOT_SUPPORTED if n < 2 or v <= vc else SUPPORTED if v >= 1.5 * vc else PARTLY
    return v_, (f"the second collision and the bounces occur ({n} contact episodes); v_obj = {v:.3f} m/s, "
                f"{pct:.0f} % above V_c (\"much larger\" is a matter of degree).")


@claim(9, "4", "The first gripper-object collision does not show as a peak on the robot (only the spring "
               "force); the peaks come from the back stop and the object.")
def _first_collision(R, _):
    t = R.t_det(BS, 70)
    early = R.peak(BS, 70, "push_force", (t - 0.005, t + 0.02)).value
    peak = R.peak(BS, 70, "push_force")
    back = R.peak(BS, 70, "effector.back_stop.F")
    ok = early < 5.0 < peak.value and abs(back.time - peak.time) < 2e-3
    return verdict(ok), (
        f"within 20 ms of the impact the push force stays below {early:.2f} N; the peak ({peak.value:.2f} N at "
        f"t = {peak.time:.4f} s) is the back-stop impact (back-stop force {back.value:.2f} N at "
        f"{back.time:.4f} s) ({fig(6)}).")


@claim(10, "4", "Hydraulic, 10 ms: the robot decelerates before the relative velocity vanishes; the object "
                "ends slower than V_c (Fig. 7a).")
def _early_braking(R, _):
    brake = R.t_det(HS, 10) + 0.01
    zero = R.first_crossing(HS, 10, relative_velocity(R, HS, 10), R.t_det(HS, 10))
    v, vc = R.metric(HS, 10, "object_final_velocity"), R.param(HS, 10, "robot.v_c")
    return verdict(brake < zero and v < vc), (
        f"braking starts at {brake:.4f} s, the relative velocity vanishes (the pressure peak) at {zero:.4f} s; "
        f"v_obj = {v:.3f} m/s {cmp(v, vc)} V_c ({fig(7)}).")


@claim(11, "4", "The dead time does not change the first peak; the second is slightly smaller (Fig. 7b).")
def _dead_time_peaks(R, _):
    a, b = R.metric(HS, 70, "peak_push_force"), R.metric(HS, 10, "peak_push_force")
    c, d = R.metric(HS, 70, "peak_pull_force"), R.metric(HS, 10, "peak_pull_force")
    same = abs(a - b) <= 1e-6 * abs(a)
    drop = 100 * (c - d) / c
    first = f"first peak {a:.3f} N in both (equal to 1e-6)" if same else f"first peak {a:.3f} -> {b:.3f} N"
    return verdict(same and 0 < drop < 25), (
        f"{first}; pull peak {c:.2f} -> {d:.2f} N ({drop:.1f} % {'smaller' if drop >= 0 else 'larger'}) "
        f"({fig(4)}, {fig(7)}).")


@claim(12, "4", "Bi-stable, 10 ms: the final velocity of the object decreases significantly (Fig. 8a).")
def _bistable_slower(R, _):
    a, b = R.metric(BS, 70, "object_final_velocity"), R.metric(BS, 10, "object_final_velocity")
    return verdict(b < 0.5 * a), f"{a:.3f} -> {b:.3f} m/s ({fig(8)})."


@claim(13, "4", "... because the faster reaction avoids the second collision between end-effector and object.")
def _second_collision(R, _):
    slow, fast = R.episodes(BS, 70, "contact.F"), R.episodes(BS, 10, "contact.F")
    brake = R.t_det(BS, 10) + 0.01
    if len(fast) < 2:
        return SUPPORTED, f"with 10 ms the gripper touches the object once ({len(slow)} times with 70 ms)."
    return NOT_SUPPORTED, (
        f"in our model the gripper still touches the object {len(fast)} times with 10 ms ({len(slow)} with 70 ms); "
        f"the second contact starts at {R.contact_start(BS, 10, fast[1]):.4f} s, after braking started at {brake:.4f} s: the object is "
        f"slower because the robot is already braking when the gripper comes back ({fig(8)}).")


@claim(14, "4", "The gripper hits the back stop with a smaller relative velocity, so the force on the robot "
                "decreases (Fig. 8b); fewer impulses than with 70 ms.")
def _smaller_back_stop_impact(R, _):
    a, b = (R.peak(BS, dt, "effector.back_stop.F").value for dt in (70, 10))
    c, d = R.metric(BS, 70, "peak_push_force"), R.metric(BS, 10, "peak_push_force")
    i70, i10 = (len(R.episodes(BS, dt, "push_force", 5.0)) for dt in (70, 10))
    return verdict(b < a and d < c and i10 < i70), (
        f"back-stop force peak {a:.2f} -> {b:.2f} N, push on the robot {c:.2f} -> {d:.2f} N; "
        f"{i10} push impulse(s) above 5 N instead of {i70} ({fig(8)}).")


# ------------------------------------------------------------------ Section 5: fixed obstacle

def bottoming(R, name, dt_ms) -> float:
    """Time [s] of the first contact with the back end-stop: its penetration d rises
    through zero (NaN if it never does)."""
    return R.first_crossing(name, dt_ms, R(name, dt_ms)["effector.back_stop.d"], 0.0, falling=False)


@claim(15, "5", "Hydraulic, 70 ms: the end-effector stops against the obstacle and stays in contact, held by "
                "the rising gas pressure (Fig. 9a).")
def _stays_in_contact(R, _):
    a, b = (R.peak(HO, dt, "contact.F", R.after(HO, dt), -1).value for dt in (70, 10))
    return verdict(a > 0), (f"after the detection the contact force stays positive: at least {a:.2f} N "
                            f"(70 ms), {b:.2f} N (10 ms) ({fig(9)}, {fig(11)}).")


@claim(16, "5", "The force on the robot first increases, then decreases slightly when the robot brakes (Fig. 9b).")
def _hydraulic_obstacle_force(R, _):
    t, tb = R.t_det(HO, 70), bottoming(R, HO, 70)
    before = R.peak(HO, 70, "push_force", (t, tb if tb == tb else R(HO, 70).t[-1])).value
    peak = R.metric(HO, 70, "peak_push_force")
    if not peak > 1.05 * before:
        return SUPPORTED, f"it rises to {before:.2f} N and does not rise further after braking starts ({fig(9)})."
    v, d, dt = R.param(HO, 70, "robot.v_c"), R.param(HO, 70, "robot.d_c"), R.param(HO, 70, "dead_time")
    det, dead, brake = R.param(HO, 70, "effector.detection_stroke"), v * dt, v * v / (2 * d)
    stroke = R.param(HO, 70, "effector.back_stop.gap")
    return NOT_SUPPORTED, (
        f"it rises to {before:.2f} N, but the robot's travel after the impact ({det * 1e3:.1f} mm to detection, "
        f"{dead * 1e3:.1f} mm of dead time at {v:g} m/s, {brake * 1e3:.1f} mm of braking at {d:g} m/s^2: about "
        f"{(det + dead + brake) * 1e3:.0f} mm) exceeds the {stroke * 1e3:.0f} mm stroke, so the gripper bottoms on "
        f"the back end-stop {(tb - t) * 1e3:.0f} ms after the detection and the robot is pushed by {peak:.2f} N "
        f"({fig(9)}). With the paper's Tables IV and VI this follows from kinematics alone, whatever the "
        "hydraulic details; the paper's Fig. 9 must have been computed with different values (a longer stroke, "
        "a shorter dead time or a harder deceleration).")


@claim(17, "5", "The end-effector's velocity becomes negative when the robot brakes: the contact force pushes it "
                "back as the oil force decreases.")
def _negative_velocity(R, _):
    a, b = (R.peak(HO, dt, "gripper_velocity", R.after(HO, dt, dt / 1e3), -1).value for dt in (70, 10))
    return verdict(a < 0 and b < 0), (f"after braking starts the gripper velocity reaches {a * 1e3:.2f} mm/s "
                                      f"(70 ms) and {b * 1e3:.2f} mm/s (10 ms).")


@claim(18, "5", "Hydraulic, 10 ms: velocities and forces are almost the same as with 70 ms (Figs. 11 vs 9).")
def _hydraulic_obstacle_dead_time(R, _):
    f70, f10 = R.metric(HO, 70, "peak_push_force"), R.metric(HO, 10, "peak_push_force")
    s10, stroke = R.metric(HO, 10, "max_stroke"), R.param(HO, 10, "effector.back_stop.gap")
    same = abs(f70 - f10) <= 0.2 * max(f70, f10)
    return verdict(same), (
        f"with 10 ms the stroke ({s10 * 1e3:.2f} mm) {'stays within' if s10 < stroke else 'reaches'} the "
        f"{stroke * 1e3:.0f} mm and the force peaks at {f10:.2f} N; with 70 ms the back-stop impact gives "
        f"{f70:.2f} N (claim 16) ({fig(11)}, {fig(9)}).")


@claim(19, "5", "Bi-stable, 70 ms: at first the end-effector decelerates and oscillates while the robot still "
                "moves; the force is very small (Fig. 10).")
def _bistable_obstacle_start(R, _):
    t = R.t_det(BO, 70)
    cross = R.first_crossing(BO, 70, R(BO, 70)["slider_x"], t)
    small = R.peak(BO, 70, "push_force", (t, cross)).value
    return verdict(small < 5.0), (
        f"the push force stays below {small:.2f} N for the first {cross - t:.3f} s after the detection, until "
        f"the slider crosses the neutral position (t = {cross:.4f} s) ({fig(10)}).")


@claim(20, "5", "It then moves toward the flange, crosses the neutral position, is thrown onto the back stop and "
                "detaches from the obstacle; the collision with the flange gives a very large impulse.")
def _bistable_obstacle_throw(R, _):
    x, c2 = R.metric(BO, 70, "min_slider_x"), R.param(BO, 70, "effector.C2")
    t = R.t_det(BO, 70)
    off = R.first_crossing(BO, 70, R(BO, 70)["contact.d"], t)  # the penetration falls through zero
    back, push = R.peak(BO, 70, "effector.back_stop.F").value, R.metric(BO, 70, "peak_push_force")
    return verdict(x < 0 and off == off and back > 0), (
        f"min x = {x * 1e3:.2f} mm (the back stop is at {-c2 * 1e3:.1f} mm); the gripper leaves the obstacle at "
        f"t = {off:.3f} s; back-stop force peak {back:.2f} N, push on the robot {push:.2f} N ({fig(10)}).")


@claim(21, "5", "Bi-stable, 10 ms: the robot stops before the slider crosses the neutral position; no back-stop "
                "impact, no peaks (Fig. 12).")
def _bistable_obstacle_fast(R, _):
    x, push = R.metric(BO, 10, "min_slider_x"), R.metric(BO, 10, "peak_push_force")
    back = R.peak(BO, 10, "effector.back_stop.F").value
    return verdict(x > 0 and back == 0 and push < 5.0), (
        f"min x = {x * 1e3:+.2f} mm {cmp(x, 0)} 0; back-stop force {'identically zero' if back == 0 else 'up to'}"
        f"{'' if back == 0 else f' {back:.2f} N'}; push force at most {push:.2f} N ({fig(12)}).")


@claim(22, "5", "With 10 ms the bi-stable force on the robot is slightly smaller than the hydraulic one.")
def _obstacle_fast_comparison(R, _):
    b, h = R.metric(BO, 10, "peak_push_force"), R.metric(HO, 10, "peak_push_force")
    return verdict(b < h), f"{b:.2f} N against {h:.2f} N ({fig(12)}, {fig(11)})."


# ------------------------------------------------------------------ conclusions and abstract

def largest_force(R, name, dt_ms) -> tuple[float, str]:
    """The largest force magnitude on the robot [N] and its direction."""
    push, pull = R.metric(name, dt_ms, "peak_push_force"), R.metric(name, dt_ms, "peak_pull_force")
    return (push, "push") if push >= pull else (pull, "pull")


@claim(23, "conclusions", "Small object: the hydraulic end-effector shows an initial force peak that decreases "
                          "rapidly, followed by a second peak at the forward end-stop.")
def _hydraulic_summary(R, verdicts):
    return verdict(verdicts[5] == verdicts[11] == SUPPORTED), "claims 5 and 11."


@claim(24, "conclusions", "Small object: the bi-stable one shows several peaks from bouncing, with higher object "
                          "velocities than the hydraulic one; faster reactions mitigate this.")
def _bistable_summary(R, _):
    n = len(R.episodes(BS, 70, "push_force", 5.0))
    b70, h70 = R.metric(BS, 70, "object_final_velocity"), R.metric(HS, 70, "object_final_velocity")
    b10 = R.metric(BS, 10, "object_final_velocity")
    return verdict(n > 1 and b70 > h70 and b10 < b70), (
        f"{n} push impulses above 5 N with 70 ms; v_obj {b70:.3f} vs {h70:.3f} m/s at 70 ms; "
        f"{b10:.3f} m/s with 10 ms.")


@claim(25, "conclusions", "Fixed obstacle: the hydraulic force is only due to the gas pressure, the gripper "
                          "always in contact.")
def _hydraulic_obstacle_summary(R, _):
    hits = {dt: bottoming(R, HO, dt) == bottoming(R, HO, dt) for dt in (70, 10)}
    f10 = R.metric(HO, 10, "peak_push_force")
    if not any(hits.values()):
        return SUPPORTED, f"no end-stop contact with either dead time ({f10:.2f} N with 10 ms)."
    if hits[70] and not hits[10]:
        return PARTLY, (f"true with 10 ms ({f10:.2f} N, no end-stop contact); with 70 ms the back-stop impact "
                        "dominates (claim 16).")
    return NOT_SUPPORTED, "the gripper reaches its back end-stop with 10 ms too."


@claim(26, "conclusions", "Fixed obstacle: the bi-stable gripper oscillates strongly and transfers a higher force "
                          "to the robot than the hydraulic one.")
def _obstacle_comparison(R, _):
    (b70, h70), (b10, h10) = ((R.metric(BO, dt, "peak_push_force"), R.metric(HO, dt, "peak_push_force"))
                              for dt in (70, 10))
    higher = [b70 > h70, b10 > h10]
    v_ = SUPPORTED if all(higher) else PARTLY if any(higher) else NOT_SUPPORTED
    t, tb = R.t_det(HO, 70), bottoming(R, HO, 70)
    mean_b, mean_h = (R.integral(n, 70, "push_force", (t, tb)) / (tb - t) for n in (BO, HO))
    return v_, (
        f"peak force on the robot, bi-stable vs hydraulic: {b70:.2f} vs {h70:.2f} N with 70 ms (the hydraulic "
        f"end-effector bottoms out, claim 16), {b10:.2f} vs {h10:.2f} N with 10 ms (claim 22). Averaged from the "
        f"detection to the hydraulic bottoming ({(tb - t) * 1e3:.0f} ms, 70 ms), the bi-stable force is "
        f"{mean_b:.2f} N against {mean_h:.2f} N.")


@claim(27, "conclusions", "With a reduced reaction time the bi-stable mechanism exerts lower forces on the robot.")
def _bistable_dead_time(R, _):
    (a, b), (c, d) = ((R.metric(n, 70, "peak_push_force"), R.metric(n, 10, "peak_push_force")) for n in (BO, BS))
    return verdict(b < a and d < c), f"{a:.2f} -> {b:.2f} N (obstacle), {c:.2f} -> {d:.2f} N (small object)."


@claim(28, "conclusions", "(Abstract) With a long dead time the hydraulic system generates smaller forces and "
                          "smaller initial object velocities than the bi-stable one (small object).")
def _abstract(R, _):
    (h, hdir), (b, bdir) = largest_force(R, HS, 70), largest_force(R, BS, 70)
    hv, bv = R.metric(HS, 70, "object_final_velocity"), R.metric(BS, 70, "object_final_velocity")
    hp, bp = R.metric(HS, 70, "peak_push_force"), R.metric(BS, 70, "peak_push_force")
    forces, speeds = h < b, hv < bv
    v_ = SUPPORTED if forces and speeds else PARTLY if forces or speeds else NOT_SUPPORTED
    force_text = (f"the largest force on the robot is smaller with the hydraulic end-effector: {h:.2f} N ({hdir}) "
                  f"vs {b:.2f} N ({bdir})" if forces else
                  f"**reversed for the force**: the largest force on the robot is larger with the hydraulic "
                  f"end-effector, {h:.2f} N ({hdir}{', the forward-stop impact' if hdir == 'pull' else ''}) vs "
                  f"{b:.2f} N ({bdir}), "
                  f"{100 * (h / b - 1):.0f} % more; only the push force is smaller ({hp:.2f} vs {bp:.2f} N)")
    impulse = ""
    if "impulse_on_robot" in R(HS, 70).metrics:
        hi, bi = R.metric(HS, 70, "impulse_on_robot"), R.metric(BS, 70, "impulse_on_robot")
        impulse = (f" The impulse on the robot over the run is {'smaller' if hi < bi else 'larger'} with the "
                   f"hydraulic end-effector: {hi:.4f} vs {bi:.4f} N.s.")
    return v_, (f"{force_text}.{impulse} Object velocities: {hv:.3f} vs {bv:.3f} m/s "
                f"({'smaller, as claimed' if speeds else 'not smaller'}).")
