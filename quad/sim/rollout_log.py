"""A rollout's record: the per-tick log the loop fills (:class:`RolloutLog`) and what it returns
(:class:`RolloutResult`); quad.sim.rollout runs the loop."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from quad.config import Params
from quad.control.locomotion import LocomotionController, TickBuffers
from quad.control.types import Observation

if TYPE_CHECKING:
    from quad.sim.load_tracking import LoadTracking


@dataclasses.dataclass(frozen=True)
class RolloutResult:
    """Arrays of one rollout; T ticks, M MPC steps (every ``ticks_per_mpc``-th tick, from tick 0).

    time_s (T,); state, reference (T, 12) eq. 6 order; forces_W (T, 4, 3) in use; forces_mpc_W
    (T, 4, 3) the MPC's; contact (T, 4) bool; tau_Nm (T, 12); q, qd (T, 12); p_foot_W, foothold_W
    (T, 4, 3); base_pos_W (T, 3); base_quat_WB (T, 4) (w, x, y, z); mpc_solve_s_tick (T,) and
    mpc_status_tick (T,) of the latest solve at each tick; command (2,).
    mpc_time_s (M,); mpc_state, mpc_reference (M, 12); mpc_solve_s (M,) build + solve wall time;
    mpc_ok (M,) bool; mpc_q (M, 12) the Q of each solve. fell: the rollout ended early on a fall
    at ``fall_time_s``. stance: the ground-force controller that ran (control.stance).
    payload_kg (T,) the payload carried at each tick (sim.disturbance); load_estimate_kg (T,) the
    online estimate of it (quad.sim.load_estimate), 0 where load_estimated is False; mpc_mass_kg (M,)
    the SRBD mass of each solve (robot.mass_kg unless mpc.adapt_mass).
    Under estimation.mode = estimator (quad.sim.sensed_rollout), else None: estimated_state (T, 12)
    the controller's body state from its estimate (``state`` stays the truth); base_vel_W (T, 3) the
    true base velocity; estimate_base_pos_W, estimate_base_vel_W (T, 3) the filter's.
    """

    time_s: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    forces_W: np.ndarray
    forces_mpc_W: np.ndarray
    contact: np.ndarray
    tau_Nm: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    p_foot_W: np.ndarray
    foothold_W: np.ndarray
    base_pos_W: np.ndarray
    base_quat_WB: np.ndarray
    mpc_solve_s_tick: np.ndarray
    mpc_status_tick: np.ndarray
    command: np.ndarray
    mpc_time_s: np.ndarray
    mpc_state: np.ndarray
    mpc_reference: np.ndarray
    mpc_solve_s: np.ndarray
    mpc_ok: np.ndarray
    mpc_q: np.ndarray
    mpc_failures: int
    fell: bool
    fall_time_s: float | None
    planned_duration_s: float
    wall_s: float
    stance: str
    payload_kg: np.ndarray
    load_estimate_kg: np.ndarray
    load_estimated: bool
    mpc_mass_kg: np.ndarray
    estimated_state: np.ndarray | None = None
    base_vel_W: np.ndarray | None = None
    estimate_base_pos_W: np.ndarray | None = None
    estimate_base_vel_W: np.ndarray | None = None


class RolloutLog:
    """Preallocated per-tick arrays, trimmed on a fall. Row ``tick`` is written by the compiled
    row copy (quad.sim.loop_kernels.record_row, on the arguments :meth:`columns` gives once, every
    tick from the same observation and buffers, refilled in place by the rollout loop);
    :meth:`result` keeps the first ``n`` rows, the ticks run. The MPC's status and solve time are
    kept per solve (:meth:`solved`) and spread over the ticks at the end (they change only at a
    solve)."""

    def __init__(self, n: int, *, fall_height_m: float, fall_tilt_rad: float):
        self.fall_height_m, self.fall_tilt_rad = fall_height_m, fall_tilt_rad
        self.state = np.zeros((n, 12))
        self.reference = np.zeros((n, 12))
        self.forces = np.zeros((n, 4, 3))
        self.forces_mpc = np.zeros((n, 4, 3))
        self.foothold = np.zeros((n, 4, 3))
        self.base_pos = np.zeros((n, 3))
        self.base_quat = np.zeros((n, 4))
        self.contact = np.zeros((n, 4), dtype=bool)
        self.tau = np.zeros((n, 12))
        self.q = np.zeros((n, 12))
        self.qd = np.zeros((n, 12))
        self.p_foot = np.zeros((n, 4, 3))
        self.mpc_tick: list[int] = []
        self.mpc_solve_s: list[float] = []
        self.mpc_status: list[str] = []
        self.mpc_ok: list[bool] = []
        self.mpc_q: list[np.ndarray] = []
        self.mpc_mass: list[float] = []

    def columns(self, obs: Observation, buf: TickBuffers, base_quat_WB: np.ndarray) -> tuple:
        """The arguments after ``i`` of quad.sim.loop_kernels.record_row, which copies this tick's
        observation, outputs and trunk quaternion into row i and checks for a fall."""
        return (self.state, self.reference, self.forces, self.contact, self.tau, self.forces_mpc, self.foothold,
                self.base_pos, self.base_quat, self.q, self.qd, self.p_foot, obs.packed, buf.packed, base_quat_WB,
                self.fall_height_m, self.fall_tilt_rad)

    def solved(self, tick: int, controller: LocomotionController) -> None:
        """Keep the MPC solve made at ``tick``: its wall time, status, usability and Q."""
        st = controller.state
        self.mpc_tick.append(tick)
        self.mpc_solve_s.append(st.last_solve_s)
        self.mpc_status.append(st.last_status)
        self.mpc_ok.append(st.last_ok)
        self.mpc_q.append(controller.q_diag)
        self.mpc_mass.append(controller.mpc.mass_kg)

    def result(self, params: Params, controller: LocomotionController, n: int, fell_at: float | None,
               planned_s: float, wall_s: float, command: np.ndarray, load: LoadTracking) -> RolloutResult:
        """The rollout's result from the first ``n`` rows (the ticks run)."""
        idx = np.array(self.mpc_tick, dtype=int)
        latest = np.searchsorted(idx, np.arange(n), side="right") - 1   # the last solve at or before each tick
        tick_s = params.sim.control_tick_s
        return RolloutResult(
            time_s=np.arange(n) * tick_s, state=self.state[:n], reference=self.reference[:n],
            forces_W=self.forces[:n], forces_mpc_W=self.forces_mpc[:n], contact=self.contact[:n],
            tau_Nm=self.tau[:n], q=self.q[:n], foothold_W=self.foothold[:n], base_pos_W=self.base_pos[:n],
            base_quat_WB=self.base_quat[:n], mpc_solve_s_tick=np.array(self.mpc_solve_s)[latest],
            mpc_status_tick=np.array(self.mpc_status)[latest], command=command.copy(),
            qd=self.qd[:n], p_foot_W=self.p_foot[:n], mpc_time_s=idx * tick_s, mpc_state=self.state[idx],
            mpc_reference=self.reference[idx], mpc_solve_s=np.array(self.mpc_solve_s),
            mpc_ok=np.array(self.mpc_ok, dtype=bool), mpc_q=np.array(self.mpc_q).reshape(-1, 12),
            mpc_failures=controller.state.mpc_failures,
            fell=fell_at is not None, fall_time_s=fell_at, planned_duration_s=planned_s, wall_s=wall_s,
            stance=params.control.stance, payload_kg=load.payload_kg[:n], load_estimate_kg=load.estimate_kg[:n],
            load_estimated=load.estimates, mpc_mass_kg=np.array(self.mpc_mass, dtype=float))
