"""Forward tangents against CasADi's integrator derivatives, forward and adjoint, on one
segment of the hydraulic small-object model (0 to 0.2 s, 400 output points, file settings).

Times (medians of 5 calls, relative to the plain integration in the same run):

* the plain CVODES integrator of the segment;
* CasADi's forward sensitivities (``F.forward(n)``: CVODES with ``nfwd = n``);
* CasADi's adjoint sensitivities (``F.reverse(n)``: CVODES's backward integration with
  checkpointing, n adjoint directions, seeded on the final state);
* the tangent method's sensitivity DAE (:mod:`cedecouple.analysis.tangent_integrators`)
  with n directions, plain CVODES.

An adjoint direction gives the gradient of one metric with respect to every parameter;
a forward direction the derivative of every metric with respect to one parameter. The
adjoint pays when the parameters outnumber the metrics by more than the ratio of the
per-direction costs.

    python benchmarks/adjoint_cost.py
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import casadi as ca
import numpy as np

import cedecouple as cd
from cedecouple.analysis.tangent_integrators import Integrators
from cedecouple.analysis.tangents import direction_seeds

MODEL = Path(__file__).resolve().parent.parent / "models" / "paper" / "hydraulic_small_object.yaml"
WRT = ["orifice_radius", "gas_preload", "dead_time", "robot.k_r", "object.m"]


def median_ms(f, reps=5) -> float:
    f()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def main():
    model = cd.load(MODEL).compile()
    # The DAE as it was measured, without the parameter-only subexpressions hoisted out
    # (cedecouple/simulate/hoist.py): a hoisted integrator takes [p; D(p)], and CasADi's
    # forward and adjoint seeds on p alone would miss D's dependence on the parameters.
    model.simulator.hoist = False
    plan = model.simulate().plan
    seg, sim = plan.steps[0], model.simulator
    pts = [float(v) for v in seg.inner] + [float(seg.end.t)]
    F = sim.create_integrator(seg.start.t, pts, plan.settings)
    pe = np.concatenate([plan.p, model.no_events()])
    ins = [seg.x0, seg.z0, pe] + [ca.DM.zeros(F.sparsity_in(i).shape) for i in range(3, F.n_in())]
    outs = F.call(ins)
    print(f"adjoint cost: segment {seg.start.t:g}-{seg.end.t:g} s, {len(pts)} points; nproc "
          f"{os.cpu_count()}, load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    base = median_ms(lambda: F.call(ins))
    rows = [("plain CVODES", base)]
    for n in (1, 2, 5):
        seeds = [np.zeros((F.size1_in(i), F.size2_in(i) * n)) for i in range(F.n_in())]
        for j in range(n):
            seeds[2][model.parameter_names.index(WRT[j]), j] = 1.0
        Ff = F.forward(n)
        rows.append((f"CasADi forward, {n} directions", median_ms(lambda: Ff(*ins, *outs, *seeds))))
    for n in (1, 2, 6):
        aseeds = [np.zeros((F.size1_out(i), F.size2_out(i) * n)) for i in range(F.n_out())]
        aseeds[0][0, -1] = 1.0
        Fr = F.reverse(n)
        rows.append((f"CasADi adjoint, {n} directions", median_ms(lambda: Fr(*ins, *outs, *aseeds), 3)))
    ints = Integrators(sim, None)
    for n in (1, 2, 5, 20):
        names = (WRT * 4)[:n]
        dP, _ = direction_seeds(model, WRT, plan.p)
        dP = np.column_stack([dP[:, WRT.index(q)] * (1 + k) for k, q in enumerate(names)])
        active = tuple(int(i) for i in np.flatnonzero(np.any(dP != 0, axis=1))) + \
            tuple(range(len(plan.p), len(pe)))
        G = ints.grid(seg.start.t, pts, plan.settings, n, active)
        dq = np.vstack([dP, np.zeros((len(pe) - len(plan.p), n))])[list(active)]
        args = dict(x0=np.concatenate([seg.x0, np.zeros(len(seg.x0) * n)]),
                    z0=np.concatenate([seg.z0, np.zeros(len(seg.z0) * n)]),
                    p=np.concatenate([pe, dq.ravel(order="F")]))
        rows.append((f"tangent DAE, {n} directions", median_ms(lambda: G(**args))))
    for label, ms in rows:
        print(f"  {label:<32} {ms:8.1f} ms  {ms / base:5.1f} x plain")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()  # --help, no options
    main()
