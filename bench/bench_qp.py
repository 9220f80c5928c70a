"""The MPC's QP solvers on the MPC's own QPs, measured in one run.

    .venv/bin/python bench/bench_qp.py [--params params.yaml] [--rollouts 30] [--capture /tmp/quad_qp.npz]

1. Capture: closed-loop 2 s rollouts (default controller, mpc.qp_solver as in params) with Q and the
   command drawn as the collect stage draws them (quad.sampling, collect.seed, rollouts 0..R-1), plus
   the reference Q at three commands; every ConvexMpc.solve input is kept, in order, per rollout
   (saved to --capture as npz and reused when it matches).
2. Every captured QP is built (condense + per-force scaling) once; each solver then solves the
   rollouts' sequences in order, warm-started from its own previous solution shifted one step
   (mpc_kernels.warm_start), as in the controller. Timed: the solver call alone (update + warm start + solve).
3. Accuracy against a tight reference (OSQP, eps 1e-10, polished, cold): objective gap relative to
   |J_ref|, worst constraint violation in N (friction rows and f_z bounds, unscaled), and the share of
   QPs whose active set (rows with slack below 1e-6 N) equals the reference's. "AS>0 ms": median time
   over the QPs whose reference active set is not empty.
4. MPC build + solve through ConvexMpc (mpc.solve, as the controller calls it) for DAQP and OSQP, and
   open-loop physics ticks of the same run (the issue's target: build + solve <= 0.15 ms or <= 6 ticks).

Timings on a loaded machine drift: compare the ratios printed, measured in this one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import daqp
import numpy as np
import osqp
import piqp
import proxsuite
import scipy.sparse as sp

from quad.config import load_params, q_from_set
from quad.control import mpc_kernels
from quad.control.mpc import ConvexMpc, condense
from quad.control.pyramid import friction_matrix
from quad.control.qp import DaqpSolver, OsqpSolver
from quad.sampling import draw_q_and_command
from quad.sim.rollout import rollout

KEYS = ("x0", "x_ref", "r_W", "contacts", "yaw", "q_diag")
ACTIVE_TOL_N = 1e-6


def capture(params, n_rollouts: int, path: str) -> list[list[dict]]:
    """The inputs of every MPC solve of the rollouts, per rollout, in order (cached in ``path``)."""
    tag = f"{n_rollouts}-{params.collect.seed}-{params.mpc.horizon_steps}"
    if os.path.exists(path):
        with np.load(path) as npz:
            data = {k: npz[k] for k in npz.files}   # each npz[k] decompresses its array: read once
        if str(data["tag"]) == tag:
            return [[{k: data[k][i] for k in KEYS} for i in np.flatnonzero(data["rollout"] == r)]
                    for r in range(int(data["rollout"].max()) + 1)]
    seqs: list[list[dict]] = []
    original = ConvexMpc.solve

    def recording_solve(self, **kw):
        seqs[-1].append({k: np.array(kw[k], copy=True) for k in KEYS})
        return original(self, **kw)

    ConvexMpc.solve = recording_solve
    c = params.collect
    runs = [draw_q_and_command(seed=c.seed, index=i, q_range=c.q_range, vx_range=c.vx_range_mps,
                               vy_range=c.vy_range_mps) for i in range(n_rollouts)]
    q_ref = np.array(q_from_set(params, "reference"))
    runs += [(q_ref, (0.5, 0.3)), (q_ref, (-0.7, 0.0)), (q_ref, (0.0, 0.6))]
    try:
        for q, command in runs:
            seqs.append([])
            rollout(params=params, q_diag=q, command_xy=command, duration_s=params.collect.duration_s)
    finally:
        ConvexMpc.solve = original
    flat = [p for s in seqs for p in s]
    np.savez_compressed(path, tag=tag, rollout=np.repeat(np.arange(len(seqs)), [len(s) for s in seqs]),
                        **{k: np.array([p[k] for p in flat]) for k in KEYS})
    return seqs


@dataclasses.dataclass
class Built:
    """One scaled QP: the ConvexMpc inputs, the condensed QP and its scaled form."""

    contacts: np.ndarray
    columns: np.ndarray
    d: np.ndarray
    P: np.ndarray
    q: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    A: np.ndarray


def build(params, prob: dict) -> Built:
    cfg = params.mpc
    qp = condense(**prob, r_weight=cfg.r_weight, mass_kg=params.robot.mass_kg,
                  inertia_B=np.diag(params.robot.inertia_B_kgm2), dt=cfg.step_s)
    d, p, q, lo, hi = mpc_kernels.scaled_qp(qp.P, qp.q, cfg.force_z_min_N, cfg.force_z_max_N)
    A = friction_matrix(q.size // 3, cfg.friction_coefficient).toarray()
    return Built(np.ascontiguousarray(prob["contacts"], dtype=bool), qp.columns, d, p, q, lo, hi, A)


class ProxQp:
    """ProxQP, dense backend, one workspace per size, warm-started with (x, z)."""

    def __init__(self, eps: float, warm: bool):
        self.eps, self.warm, self.qps = eps, warm, {}

    def solve(self, P, q, lower, upper, x_warm, y_warm, A):
        n, m = q.size, lower.size
        lo = np.where(lower <= -1e29, -1e20, lower)
        qp = self.qps.get(n)
        if qp is None:
            qp = proxsuite.proxqp.dense.QP(n, 0, m)
            qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = self.eps, 0.0, False
            qp.settings.initial_guess = (proxsuite.proxqp.InitialGuess.WARM_START if self.warm
                                         else proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS)
            qp.init(P, q, None, None, A, lo, upper)
            self.qps[n] = qp
        else:
            qp.update(H=P, g=q, l=lo, u=upper)
        if self.warm:
            qp.solve(x_warm, None, y_warm)
        else:
            qp.solve()
        ok = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        return ok, qp.results.info.iter, qp.results.x.copy(), qp.results.z.copy()


class Piqp:
    """PIQP, dense, one workspace per size (an interior-point method: no warm start)."""

    def __init__(self, eps: float):
        self.eps, self.solvers = eps, {}

    def solve(self, P, q, lower, upper, x_warm, y_warm, A):
        n = q.size
        lo = np.where(lower <= -1e29, -np.inf, lower)
        pf = np.asfortranarray(P)
        s = self.solvers.get(n)
        if s is None:
            s = piqp.DenseSolver()
            s.settings.eps_abs, s.settings.eps_rel, s.settings.verbose = self.eps, 0.0, False
            s.setup(pf, q, None, None, np.asfortranarray(A), lo, upper)
            self.solvers[n] = s
        else:
            s.update(P=pf, c=q, h_l=lo, h_u=upper)
        status = s.solve()
        return status == piqp.PIQP_SOLVED, int(s.result.info.iter), s.result.x.copy(), \
            s.result.z_u.copy() - s.result.z_l.copy()


class DaqpModel:
    """daqp.Model: one workspace per size, updated (H, f, bounds, sense from the signs of y)."""

    def __init__(self, cfg):
        self.cfg, self.models = cfg, {}

    def solve(self, P, q, lower, upper, x_warm, y_warm, A):
        sense = np.zeros(lower.size, dtype=np.int32)
        sense[y_warm > 0.0] = 1
        sense[y_warm < 0.0] = 3
        m = self.models.get(q.size)
        if m is None:
            m = self.models[q.size] = daqp.Model()
            m.setup(P, q, A, upper, lower, sense)
            m.settings = dict(primal_tol=self.cfg.primal_tol, dual_tol=self.cfg.dual_tol)
        else:
            m.update(H=P, f=q, bupper=upper, blower=lower, sense=sense)
        x, _, flag, info = m.solve()
        return flag in (1, 2), info["iterations"], np.asarray(x), np.asarray(info["lam"])


class Wrapped:
    """A quad.control.qp solver in the bench's call form."""

    def __init__(self, solver):
        self.solver = solver

    def solve(self, P, q, lower, upper, x_warm, y_warm, A):
        r = self.solver.solve(P, q, lower, upper, x_warm, y_warm)
        return r.ok, r.iterations, np.array(r.x), np.array(r.y)


def reference(b: Built) -> np.ndarray:
    s = osqp.OSQP()
    s.setup(P=sp.csc_matrix(np.triu(b.P)), q=b.q, A=sp.csc_matrix(b.A), l=b.lower, u=b.upper, verbose=False,
            eps_abs=1e-10, eps_rel=1e-10, max_iter=1000000, polishing=True, scaling=10)
    r = s.solve(raise_error=False)
    assert r.info.status == "solved", r.info.status
    return r.x


def measures(b: Built, z: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(objective, worst violation N, active rows bool) of z; rows unscaled with their force's d."""
    ax = b.A @ z
    d_row = np.repeat(b.d[::3], 5)
    viol = np.maximum(np.maximum(ax - b.upper, b.lower - ax), 0.0) * d_row
    slack = np.minimum(np.abs(b.upper - ax), np.abs(ax - b.lower)) * d_row
    return 0.5 * z @ b.P @ z + b.q @ z, float(viol.max()), slack <= ACTIVE_TOL_N


def run_solver(solver, seqs_built, refs):
    """Solve every sequence in order, warm-started from this solver's shifted previous solution."""
    times, gaps, viols, same_as, fails, iters, constrained = [], [], [], 0, 0, [], []
    i = 0
    for seq in seqs_built:
        n_steps = seq[0].contacts.shape[0]
        last_f, last_y = np.zeros((n_steps, 4, 3)), np.zeros((n_steps, 4, 5))
        for b in seq:
            x_w, y_w = mpc_kernels.warm_start(last_f, last_y, b.contacts, b.columns, b.d)
            start = time.perf_counter()
            ok, it, z, y = solver.solve(b.P, b.q, b.lower, b.upper, x_w, y_w, b.A)
            times.append(time.perf_counter() - start)
            iters.append(it)
            j_ref, _, act_ref = refs[i]
            constrained.append(bool(act_ref.any()))
            i += 1
            if not ok or not np.all(np.isfinite(z)):
                fails += 1
                last_f = mpc_kernels.shifted(last_f, b.contacts)
                continue
            j, v, act = measures(b, z)
            gaps.append((j - j_ref) / max(abs(j_ref), 1e-12))
            viols.append(v)
            same_as += bool(np.array_equal(act, act_ref))
            forces = np.empty(n_steps * 12)
            last_y = mpc_kernels.accept(z, y, b.d, b.columns, b.contacts, 0.6, 0.0, 150.0, forces)
            last_f = forces.reshape(n_steps, 4, 3)
    t = np.array(times) * 1e3
    g = np.array(gaps)
    return dict(mean=t.mean(), constrained=np.median(t[np.array(constrained)]), median=np.median(t),
                p90=np.percentile(t, 90), iters=np.median(iters), fails=fails,
                gap_max=g.max(initial=0.0), gap_min=g.min(initial=0.0), viol=max(viols, default=0.0),
                active=same_as / len(times))


def mpc_timing(params, seqs, kind: str) -> float:
    """Median ConvexMpc.solve (build + solve) wall time, ms, with mpc.qp_solver = kind."""
    cfg = dataclasses.replace(params.mpc, qp_solver=kind)
    out = []
    for seq in seqs:
        mpc = ConvexMpc(params.robot, cfg)
        for prob in seq:
            out.append(mpc.solve(**prob).solve_s)
    return float(np.median(out)) * 1e3


def physics_tick_ms(params) -> float:
    """Open-loop physics per control tick (bench_controller.replay of a short rollout), ms."""
    from bench_controller import replay  # bench/ is on sys.path when this script runs
    res = rollout(params=params, q_diag=np.array(q_from_set(params, "reference")), command_xy=(0.5, 0.3),
                  duration_s=2.0)
    walls = [replay(params, res.tau_Nm)[0] for _ in range(3)]
    return float(np.median(walls)) / len(res.time_s) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--rollouts", type=int, default=30)
    ap.add_argument("--capture", default="/tmp/quad_qp_capture.npz")
    args = ap.parse_args()
    params = load_params(args.params)
    seqs = capture(params, args.rollouts, args.capture)
    built = [[build(params, p) for p in s] for s in seqs]
    flat = [b for s in built for b in s]
    print(f"{len(flat)} QPs from {len(seqs)} rollouts; n = {min(b.q.size for b in flat)}..."
          f"{max(b.q.size for b in flat)} variables, {min(b.lower.size for b in flat)}..."
          f"{max(b.lower.size for b in flat)} rows")
    t0 = time.perf_counter()
    refs = [measures(b, reference(b)) for b in flat]
    print(f"reference: OSQP eps 1e-10 polished ({time.perf_counter() - t0:.0f} s)")
    o, dq = params.mpc.osqp, params.mpc.daqp

    def rows_of(n):
        return friction_matrix(n // 3, params.mpc.friction_coefficient).toarray()

    solvers = {
        "osqp (today: eps 1e-3, warm)": Wrapped(OsqpSolver(o, rows_of)),
        f"daqp: row rounds {dq.row_rounds}, warm": Wrapped(DaqpSolver(dq, rows_of)),
        f"daqp: row rounds {dq.row_rounds}, cold": Wrapped(DaqpSolver(dq, rows_of, warm=False)),
        "daqp: unconstrained step, warm": Wrapped(DaqpSolver(dataclasses.replace(dq, row_rounds=0), rows_of)),
        "daqp.solve only, warm": Wrapped(DaqpSolver(dq, rows_of, unconstrained_first=False)),
        "daqp.solve only, cold": Wrapped(DaqpSolver(dq, rows_of, warm=False, unconstrained_first=False)),
        "daqp.Model update, warm": DaqpModel(dq),
        "proxqp dense eps 1e-6 (warm)": ProxQp(1e-6, True),
        "piqp dense eps 1e-6": Piqp(1e-6),
    }
    results = {}
    for name, s in solvers.items():
        results[name] = run_solver(s, built, refs)
        print(f"  {name}: done", flush=True)
    base = results["osqp (today: eps 1e-3, warm)"]["median"]
    print(f"\n{'solver':32s} {'median ms':>9s} {'p90 ms':>7s} {'mean ms':>7s} {'AS>0 ms':>7s} {'x osqp':>6s} "
          f"{'iters':>5s} {'fails':>5s} {'rel gap min..max':>21s} {'viol N':>8s} {'same AS':>7s}")
    for name, r in results.items():
        print(f"{name:32s} {r['median']:9.4f} {r['p90']:7.4f} {r['mean']:7.4f} {r['constrained']:7.4f} "
              f"{r['median'] / base:6.2f} "
              f"{r['iters']:5.0f} {r['fails']:5d} {r['gap_min']:10.1e}..{r['gap_max']:9.1e} {r['viol']:8.1e} "
              f"{r['active']:7.1%}")
    t_daqp, t_osqp = mpc_timing(params, seqs, "daqp"), mpc_timing(params, seqs, "osqp")
    tick = physics_tick_ms(params)
    print(f"\nConvexMpc.solve (build + solve) median at horizon {params.mpc.horizon_steps}: daqp {t_daqp:.3f} ms, "
          f"osqp {t_osqp:.3f} ms (daqp / osqp {t_daqp / t_osqp:.2f})")
    print(f"open-loop physics tick {tick:.4f} ms: daqp MPC = {t_daqp / tick:.1f} ticks, osqp {t_osqp / tick:.1f} "
          f"(target <= 0.15 ms or <= 6 ticks)")


if __name__ == "__main__":
    main()
