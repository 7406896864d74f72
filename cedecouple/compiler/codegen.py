"""Block solving and code generation: from the matched equations to a :class:`Model`.

The matched equations are ordered block-lower-triangular; blocks of one BLT level are
solved together. Linear blocks are solved symbolically, nonlinear blocks (and linear
ones larger than ``max_linear_block``) become algebraic states (a semi-explicit index-1
DAE for IDAS). Every variable, output, condition, time event and start value is then
expressed in the states, algebraic states, parameters, event times and time, and the
:class:`~cedecouple.model.Model` is built from these expressions.

Builds on :class:`~cedecouple.compiler.wellposed.StructuralAnalysis`; used by
:mod:`cedecouple.compiler.pipeline`.
"""

from __future__ import annotations

from collections import defaultdict

import casadi as ca
import numpy as np

from . import structure
from .aliases import KNOWN
from ..errors import ModelError
from .flatten import FlatModel
from .sxvectors import _foreign, _index, _split, _vcat
from .wellposed import StructuralAnalysis

__all__ = ["CodeGenerator"]


class CodeGenerator(StructuralAnalysis):
    """Step 4 of :mod:`cedecouple.compiler.pipeline`: block solving, then the Model."""

    def __init__(self, fm: FlatModel, max_linear_block: int = 24, jit: bool = False):
        if isinstance(max_linear_block, bool) or not isinstance(max_linear_block, (int, np.integer)) \
                or max_linear_block < 0:
            raise ModelError(f"compile option max_linear_block must be a non-negative integer, "
                             f"got {max_linear_block!r}")
        if not isinstance(jit, bool):
            raise ModelError(f"compile option jit must be True or False, got {jit!r}")
        super().__init__(fm)
        self.max_linear_block = int(max_linear_block)
        self.jit = jit

    def solve(self):
        m = self.matching
        unk_of = m.unk_of
        matched = [e for e in range(len(self.res)) if unk_of[e] >= 0]
        blocks = structure.blt(self.rows, m, matched)
        self._res_vec = _vcat(self.res)
        self._unk_vec = _vcat(self.unk_syms)
        # level of a block: one more than the deepest block it depends on
        block_of_unk: dict[int, int] = {}
        levels: dict[int, list[int]] = defaultdict(list)
        level_of: list[int] = []
        for b, block in enumerate(blocks):
            lv = 0
            for e in block:
                for k in self.rows[e]:
                    bb = block_of_unk.get(k)
                    if bb is not None:
                        lv = max(lv, level_of[bb] + 1)
            level_of.append(lv)
            levels[lv].append(b)
            for e in block:
                block_of_unk[int(unk_of[e])] = b
        order_k: list[int] = []  # solved unknowns, dependencies first
        order_x: list[ca.SX] = []  # vectors of their solutions, in terms of earlier unknowns
        alg: list[tuple[int, int]] = []  # (unknown, equation) pairs kept as algebraic states
        for lv in sorted(levels):
            scalar = [blocks[b][0] for b in levels[lv] if len(blocks[b]) == 1]
            if scalar:
                self._solve_scalars(scalar, order_k, order_x, alg)
            for b in levels[lv]:
                if len(blocks[b]) > 1:
                    self._solve_block(blocks[b], order_k, order_x, alg)
        self.alg_syms = [self.unk_syms[k] for k, _ in alg]
        self.alg_start = [0.0 if self.unk_is_der[k] else self.vars[self.unk_var[k]].start
                          for k, _ in alg]
        alg_res = _index(self._res_vec, [e for _, e in alg])
        red = _index(self._res_vec, self.redundant_candidates)
        # resolve the solutions into each other: explicit in states, algebraic states,
        # parameters, event times and time
        if order_k:
            vdef, ex = ca.substitute_inplace([_index(self._unk_vec, order_k)], [ca.vertcat(*order_x)],
                                             [alg_res, red], False)
            self.sol_vec = vdef[0]
            alg_res, red = ex
        else:
            self.sol_vec = ca.SX(0, 1)
        self.sol_pos = {k: i for i, k in enumerate(order_k)}
        self.alg_pos = {k: i for i, (k, _) in enumerate(alg)}
        self.alg_res = alg_res
        self.Zalg = _vcat(self.alg_syms)
        self.check_redundant(_split(red), self.Zalg)

    def solved_vector(self, ks: list[int]) -> ca.SX:
        """The solutions of unknowns ks (algebraic states stand for themselves)."""
        src = ca.vertcat(self.sol_vec, self.Zalg)
        n = self.sol_vec.numel()
        return _index(src, [self.sol_pos[k] if k in self.sol_pos else n + self.alg_pos[k] for k in ks])

    def _solve_scalars(self, eqs: list[int], order_k, order_x, alg):
        """One BLT level of single-equation blocks: independent of each other, solved at once."""
        ks = [int(self.matching.unk_of[e]) for e in eqs]
        res = _index(self._res_vec, eqs)
        U = _index(self._unk_vec, ks)
        dg = ca.diag(ca.jacobian(res, U))  # each equation holds only its own unknown of U
        present = set(dg.sparsity().row())
        for i, e in enumerate(eqs):
            if i not in present:
                self._singular([e], [ks[i]])
        dg = ca.densify(dg)
        if self.max_linear_block >= 1:
            nonlin = set(ca.jacobian_sparsity(dg, U).get_triplet()[0])
        else:
            nonlin = set(range(len(eqs)))
        lin = [i for i in range(len(eqs)) if i not in nonlin]
        if lin:
            r_lin, U_lin, d_lin = (res, U, dg) if len(lin) == len(eqs) else (res[lin], U[lin], dg[lin])
            r0 = ca.substitute(r_lin, U_lin, ca.DM.zeros(len(lin)))
            order_k.extend(ks[i] for i in lin)
            order_x.append(-r0 / d_lin)
        for i in sorted(nonlin):
            alg.append((ks[i], eqs[i]))

    def _solve_block(self, block: list[int], order_k, order_x, alg):
        unks = [int(self.matching.unk_of[e]) for e in block]
        res = _index(self._res_vec, block)
        U = _index(self._unk_vec, unks)
        J = ca.jacobian(res, U)
        if not ca.depends_on(J, U) and len(unks) <= self.max_linear_block:
            if ca.sprank(J.sparsity()) < len(unks) or self._always_singular(J):
                self._singular(block, unks)
            r0 = ca.substitute(res, U, ca.DM.zeros(len(unks)))
            order_k.extend(unks)
            order_x.append(ca.solve(J, -r0))
        else:
            alg.extend(zip(unks, block))

    def _always_singular(self, J: ca.SX) -> bool:
        """Is the square matrix J (of knowns and earlier unknowns) rank deficient at
        three random points? (Then it is singular whatever the values.)"""
        n = J.size1()
        syms = ca.symvar(J)
        if not syms:
            return np.linalg.matrix_rank(np.array(ca.DM(ca.evalf(J)))) < n
        f = ca.Function("block_jacobian", [_vcat(syms)], [ca.densify(J)])
        for _ in range(3):
            Jn = np.array(f(self.rng.uniform(0.5, 2.0, len(syms))))
            if not np.all(np.isfinite(Jn)) or np.linalg.matrix_rank(Jn) == n:
                return False
        return True

    @staticmethod
    def _check_free(what: str, names: list[str], vec: ca.SX, args) -> None:
        """Generated expressions may only depend on the function inputs."""
        foreign = _foreign(vec, args)
        if not foreign:
            return
        rows = sorted(set(ca.jacobian_sparsity(vec, _vcat(foreign)).get_triplet()[0]))
        shown = ", ".join(f"'{names[r]}'" for r in rows[:6])
        raise ModelError(f"{what} {shown} depend(s) on {', '.join(sorted({s.name() for s in foreign})[:6])}, "
                         "which the model cannot compute (not a variable, parameter, event time "
                         "or the time)")

    def build(self, model_class):
        fm = self.fm
        n_var = len(self.sym)
        ode_v = self.solved_vector([self.col_of[u] for u in self.state_vars])
        Zalg = self.Zalg
        alg_v = self.alg_res
        # the value of every root: states stand for themselves, the others are solved,
        # optional flange velocities follow by the chain rule
        opt = sorted(self.optional)
        opt_vals: list[ca.SX] = []
        if opt:
            state_pos = {u: i for i, u in enumerate(self.state_vars)}
            d_parts, alg_pos, alg_k = [], [], []
            for n, j in enumerate(opt):
                w = self.vel_member[self.unk_var[j]]
                rs, ss, os_ = self.find(self.deriv_pos[w])
                d = ca.jacobian(self._off(os_), self.t)
                if rs != KNOWN:
                    if self.is_state[rs]:
                        d = d + (ode_v[state_pos[rs]] if ss == 1.0 else -ode_v[state_pos[rs]])
                    else:
                        alg_pos.append((n, ss))
                        alg_k.append(self.col_of[rs])
                d_parts.append(d)
            if alg_k:
                S = self.solved_vector(alg_k)
                dS = ca.jtimes(S, self.X, ode_v) + ca.jacobian(S, self.t)
                if Zalg.numel() and ca.depends_on(S, Zalg):
                    # dz/dt from the time derivative of the algebraic equations g = 0
                    g = self.alg_res
                    zdot = -ca.solve(ca.jacobian(g, Zalg),
                                     ca.jtimes(g, self.X, ode_v) + ca.jacobian(g, self.t))
                    dS = dS + ca.jtimes(S, Zalg, zdot)
                dS = _split(dS)
                for (n, ss), ds in zip(alg_pos, dS):
                    d_parts[n] = d_parts[n] + (ds if ss == 1.0 else -ds)
            for j, d in zip(opt, d_parts):
                _, sw, ow = self.find(self.vel_member[self.unk_var[j]])  # member = sw * root + ow
                val = d if ow is None else d - ow
                opt_vals.append(val if sw == 1.0 else -val)
        # one source vector: [variables; solutions; algebraic states; optional velocities]
        n_sol = self.sol_vec.numel()
        n_alg = Zalg.numel()
        src = ca.vertcat(self.V, self.sol_vec, Zalg, _vcat(opt_vals))
        opt_pos = {j: n for n, j in enumerate(opt)}
        pos: dict[int, int] = {}
        for j, u in enumerate(self.unk_var):
            if self.is_state[u]:
                pos[u] = u
            elif j in opt_pos:
                pos[u] = n_var + n_sol + n_alg + opt_pos[j]
            elif j in self.sol_pos:
                pos[u] = n_var + self.sol_pos[j]
            else:
                pos[u] = n_var + n_sol + self.alg_pos[j]
        allv = self._alias_vectors(list(range(n_var)), src, pos.__getitem__)
        # variables of exposed ports under their exposed names too (robot.flange.f for
        # robot.mass.flange_b.f), so results, metrics and plots accept either name
        var_names = list(self.names)
        index = {n: k for k, n in enumerate(self.names)}
        extra = []
        for alias, leaf in fm.port_aliases.items():
            for var in fm.port_symbols[leaf]:
                name = f"{alias}.{var}"
                if name not in index:
                    index[name] = len(var_names)
                    var_names.append(name)
                    extra.append(index[f"{leaf}.{var}"])
        all_named = ca.vertcat(allv, allv[extra]) if extra else allv
        # outputs declared on the system (expressions of flat variable symbols)
        out_names = list(fm.outputs)
        outs = ca.SX(0, 1)
        if out_names:
            done: dict = {}
            out_list = []
            for n in out_names:
                expr = self.free_params(self.output_expr(n, fm.outputs[n], done))
                done[n] = expr
                out_list.append(expr)
            outs = ca.substitute(_vcat(out_list), self.V, allv)
        # conditions, in this order: events, invariants, switches
        cond = [e.condition for e in self.events] + [expr for _, _, expr in fm.invariants]
        cond += [expr for _, expr, _ in fm.switches]
        cond_names = [e.name for e in self.events] + [f"{o}: {msg}" for o, msg, _ in fm.invariants]
        cond_names += [name for name, _, _ in fm.switches]
        cond_v = ca.substitute(self.free_params(_vcat([ca.SX(c) for c in cond])), self.V, allv) \
            if cond else ca.SX(0, 1)
        tev = [ca.SX(te) for _, te in fm.time_events]
        tev_v = ca.substitute(self.free_params(_vcat(tev)), self.V, allv) if tev else ca.SX(0, 1)
        if tev and ca.depends_on(tev_v, ca.vertcat(self.X, Zalg, self.t)):
            raise ModelError("a time event depends on a variable; it may depend only on "
                             "parameters and event times")
        x0 = self.free_params(self._start_vector([self.vars[u].start for u in self.state_vars]))
        z0 = self.free_params(self._start_vector(self.alg_start))
        start_checks = self._merged_start_checks()
        args = [self.t, self.X, Zalg, self.P, self.E]
        self._check_free("output", out_names, outs, args)
        self._check_free("condition", cond_names, cond_v, args)
        self._check_free("time event", [n for n, _ in fm.time_events], tev_v, [self.P, self.E])
        self._check_free("start value of", [self.names[u] for u in self.state_vars], x0, [self.P])
        self._check_free("start value of", [str(z) for z in self.alg_syms], z0, [self.P])
        return model_class(
            name=fm.name, fm=fm, t=self.t, X=self.X, Z=Zalg, P=self.P, E=self.E,
            ode=ode_v, alg=alg_v,
            state_names=[self.names[u] for u in self.state_vars],
            alg_names=[str(s) for s in self.alg_syms],
            var_names=var_names, var_exprs=all_named,
            out_names=out_names, out_exprs=outs,
            conditions=cond_v, time_events=tev_v,
            x0=x0, z0=z0,
            free_params=self.free, dep_params=self.dep,
            dep_exprs=_vcat(self.dep_exprs),
            events=self.events, jit=self.jit,
            merged=[self.names[u] for u in range(n_var) if self.is_state[u] and u in self.parent],
            promoted=[self.names[u] for u in self.promoted],
            invariants=[(owner, message) for owner, message, _ in fm.invariants],
            switches=[(name, direction) for name, _, direction in fm.switches],
            start_checks=start_checks,
        )

    def _merged_start_checks(self):
        """For each state merged into another (rigidly joined masses): its name, the
        representative's, the start parameter it declared, and the mismatch of its own
        start with the position the joint imposes (an expression of the parameters)."""
        checks = []
        for u in range(len(self.names)):
            if not (self.is_state[u] and u in self.parent):
                continue
            r, s, o = self.find(u)
            if r == KNOWN or not self.is_state[r]:
                continue
            imposed = (s * ca.SX(self.vars[r].start)) + (0 if o is None else o)
            mismatch = self.free_params(ca.SX(self.vars[u].start) - imposed)
            decl = type(self.fm.leaves[self.vars[u].owner])._variables[self.names[u].rsplit(".", 1)[1]]
            param = f"{self.vars[u].owner}.{decl.start}" if isinstance(decl.start, str) else None
            checks.append((self.names[u], self.names[r], param, mismatch))
        return checks

    def output_expr(self, name, spec, done=None):
        """An output: ``(prefix, spec)`` with spec an SX expression of flat symbols, or
        text naming variables, parameters and earlier outputs relative to the prefix."""
        prefix, spec = spec if isinstance(spec, tuple) else ("", spec)
        if not isinstance(spec, str):
            return ca.SX(spec)
        from ..core.expressions import parse_expression
        if not hasattr(self, "_name_table"):
            table = {n: v.symbol for n, v in self.fm.variables.items()}
            table.update({n: p.symbol for n, p in self.fm.parameters.items()})
            table.update({e.name: e.symbol for e in self.events})
            # names through exposed ports: robot.flange.f for robot.mass.flange_b.f
            for alias, leaf in self.fm.port_aliases.items():
                for var, sym in self.fm.port_symbols[leaf].items():
                    table.setdefault(f"{alias}.{var}", sym)
            self._name_table = table
        table = dict(self._name_table)
        table.update(done or {})
        names = {"time": self.t}
        if prefix:
            names.update({n[len(prefix):]: v for n, v in table.items() if n.startswith(prefix)})
        else:
            names.update(table)
        return parse_expression(spec, names, what=f"output '{name}'")

    @staticmethod
    def _start_vector(starts) -> ca.SX:
        consts: dict[float, ca.SX] = {}
        items = []
        for s in starts:
            if isinstance(s, ca.SX):
                items.append(s)
            else:
                v = float(s)
                if v not in consts:
                    consts[v] = ca.SX(v)
                items.append(consts[v])
        return _vcat(items)
