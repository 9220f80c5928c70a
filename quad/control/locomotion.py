"""The locomotion controller: gait + MPC + swing + stance, stepped once per control tick.

The MPC is re-solved every ``ticks_per_mpc`` ticks (13 x 1.8 ms = one 23.4 ms
MPC step by default); in between, the first step's forces of the latest plan
are applied. Everything the controller remembers between ticks lives in one
:class:`ControllerState` with named fields.

Body state (12,), eq. 6 order: [roll, pitch, yaw, p_com (3), w_W (3), v_com (3)].
p is the position of the MPC model's COM (robot.com_B_m in the trunk frame),
so the height the controller regulates, and that error norms measure, is the
COM height, about 2 cm below the trunk origin.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from quad.config import Params
from quad.control import gains, layout, swing, tick_kernel
from quad.control.compiled import bind_kernel
from quad.control.gait import Gait
from quad.control.mpc import ConvexMpc
from quad.control.types import ControlOutput, Observation

if TYPE_CHECKING:
    from quad.robot.model import Robot

STANDARD_GRAVITY_MPS2 = 9.81
FLOATING_BASE_DOF = 6


def _memory_field(name: str) -> property:
    def get(self):
        value = self._views[name]
        return float(value) if value.ndim == 0 else value

    def set_(self, value) -> None:       # written into the record: a bound tick sees it
        self._views[name][...] = value

    return property(get, set_, doc=f"{name}: a view of the memory record's field (assigning writes into it)")


class ControllerState:
    """Memory of the controller between ticks (all world frame).

    The arrays the compiled tick reads and writes live in one record ``memory``
    (quad.control.layout.MEMORY), shown as attributes: p_xy_des_W (2,) desired COM xy,
    integrated from the command; yaw_des_rad; forces_W (4, 3) forces of the latest plan's first
    step; liftoff_W (4, 3) each foot at its last lift-off; was_contact (4,) bool. Assigning one
    writes into the record. Python-side counters: mpc_failures (failed solves so far),
    last_status (OSQP's last status), last_ok (whether that solve was usable), last_solve_s
    (wall time of the last MPC build + solve).
    """

    p_xy_des_W = _memory_field("p_xy_des_W")
    yaw_des_rad = _memory_field("yaw_des_rad")
    forces_W = _memory_field("forces_W")
    liftoff_W = _memory_field("liftoff_W")
    was_contact = _memory_field("was_contact")

    def __init__(self, *, p_xy_des_W: np.ndarray, yaw_des_rad: float, liftoff_W: np.ndarray):
        self.memory = layout.new_record(layout.MEMORY)
        self._views = layout.views(self.memory)
        self.p_xy_des_W, self.yaw_des_rad, self.liftoff_W = p_xy_des_W, yaw_des_rad, liftoff_W
        self.was_contact = True
        self.mpc_failures = 0
        self.last_status = ""
        self.last_ok = True
        self.last_solve_s = 0.0


def body_state(obs: Observation, com_B: np.ndarray) -> np.ndarray:
    """The 12-element body state of eq. 6 from an observation (COM position and velocity); the
    reference of tick_kernel.begin_tick."""
    com_W = obs.R_WB @ com_B
    c, w = com_W.tolist(), obs.w_W.tolist()
    w_cross_c = [w[1] * c[2] - w[2] * c[1], w[2] * c[0] - w[0] * c[2], w[0] * c[1] - w[1] * c[0]]
    return np.concatenate([obs.rpy, obs.p_base_W + com_W, obs.w_W, obs.v_base_W + w_cross_c])


@dataclasses.dataclass(frozen=True)
class TickBuffers:
    """Outputs of one control tick (overwritten every tick): views of one record ``packed``
    (quad.control.layout.TICK, where the shapes are declared).

    state, reference (12,) eq. 6 order; com_W (3,) COM offset from the trunk origin; tau_Nm (12,);
    forces_W (4, 3) in use, forces_mpc_W (4, 3) the MPC's; p_foot_des_W, v_foot_des_W, foothold_W
    (4, 3); qd_plan (12,); qdd (nv,) WBIC's; since_touchdown (4,) ticks; contact (4,) bool.
    """

    state: np.ndarray
    reference: np.ndarray
    com_W: np.ndarray
    tau_Nm: np.ndarray
    forces_W: np.ndarray
    forces_mpc_W: np.ndarray
    p_foot_des_W: np.ndarray
    v_foot_des_W: np.ndarray
    foothold_W: np.ndarray
    qd_plan: np.ndarray
    qdd: np.ndarray
    since_touchdown: np.ndarray
    contact: np.ndarray
    packed: np.ndarray

    @classmethod
    def empty(cls, nv: int) -> TickBuffers:
        packed = layout.new_record(layout.TICK, nv)
        return cls(**layout.views(packed), packed=packed)


class LocomotionController:
    """Composes the pieces; ``step`` maps (observation, command) to joint torques."""

    def __init__(self, params: Params, *, q_diag: np.ndarray, robot: Robot):
        """robot: the model's names resolved (quad.robot.model.Robot): its actuators' torque
        limits and the dof columns of the whole-body quantities."""
        self.params = params
        self.set_q(q_diag)
        self.torque_limit_Nm = np.asarray(robot.torque_limit_Nm, dtype=float)
        self.ticks_per_mpc = params.ticks_per_mpc
        self.tick_s = params.sim.control_tick_s
        self.gait = Gait.from_config(params.gait, self.ticks_per_mpc)
        self.mpc = ConvexMpc(params.robot, params.mpc)
        self.com_B = np.asarray(params.robot.com_B_m)
        self.kp_B = np.asarray(params.swing.kp_B_N_per_m)
        self.kd_B = np.asarray(params.swing.kd_B_Ns_per_m)
        self.leg_gains = gains.leg_gains(params, cycle_ticks=self.gait.cycle_ticks,
                                         stance_ticks=self.gait.stance_ticks, offset_ticks=self.gait.offset_ticks,
                                         torque_limit_Nm=self.torque_limit_Nm)
        wbic_args = dict(mu=params.mpc.friction_coefficient, fz_min=params.mpc.force_z_min_N,
                         fz_max=params.mpc.force_z_max_N, damping_Nms_per_rad=params.robot.joint_damping_Nms_per_rad,
                         torque_limit_Nm=self.torque_limit_Nm, free_dof=robot.free_dof, leg_dof=robot.dof_idx)
        self.wbic_gains = gains.wbic_gains(params.stance.wbic, **wbic_args)
        self.use_wbic = params.control.stance == "wbic"
        self.wbic_failures = 0          # ticks whose WBIC QP did not converge (the J^T f torques were used)
        self.state: ControllerState | None = None

    def set_q(self, q_diag: np.ndarray) -> None:
        """Use another Q diagonal (12,) from the next MPC solve on (a Q schedule follows the command)."""
        q_diag = np.asarray(q_diag, dtype=float)
        if q_diag.shape != (12,) or not np.all(np.isfinite(q_diag)) or np.any(q_diag < 0):
            raise ValueError(f"q_diag: expected 12 finite non-negative weights, got {q_diag!r}")
        self.q_diag = q_diag.copy()

    def reset(self, obs: Observation) -> None:
        """Start from the robot as observed: desired xy and yaw where it is, every foot planted."""
        x = body_state(obs, self.com_B)
        self.state = ControllerState(p_xy_des_W=x[3:5], yaw_des_rad=float(obs.rpy[2]), liftoff_W=obs.p_foot_W)
        self.mpc = ConvexMpc(self.params.robot, self.params.mpc)

    def step(self, obs: Observation, v_cmd_xy: np.ndarray) -> ControlOutput:
        """One control tick at obs.tick. v_cmd_xy (2,) commanded COM velocity in the world frame, m/s.

        The allocating path: fresh outputs every call (nothing returned aliases the observation or
        the controller's state); a simulator that refills its buffers in place uses :meth:`bind`."""
        buf = TickBuffers.empty(FLOATING_BASE_DOF + obs.qd.size)
        solved = self.bind(obs, buf, np.array([v_cmd_xy[0], v_cmd_xy[1], 0.0]))(obs.tick)
        return ControlOutput(tau_Nm=buf.tau_Nm, forces_W=buf.forces_W, forces_mpc_W=buf.forces_mpc_W,
                             contact=buf.contact, p_foot_des_W=buf.p_foot_des_W, foothold_W=buf.foothold_W,
                             state=buf.state, reference=buf.reference, mpc_solved=solved)

    def bind(self, obs: Observation, buf: TickBuffers, v_cmd_W: np.ndarray, *,
             plain_dispatch: bool | None = None) -> BoundTick:
        """The control tick bound to these objects (see :class:`BoundTick` for what it reads and
        writes each call). Resets the controller from ``obs`` as it is now if it has not been reset.
        plain_dispatch: numba's per-call dispatch instead of the bound entry points (default:
        the QUAD_PLAIN_DISPATCH environment variable, quad.control.compiled)."""
        if self.state is None:
            self.reset(obs)
        return BoundTick(self, obs, buf, v_cmd_W, plain_dispatch)

    def _footholds(self, obs: Observation, x: np.ndarray, v_cmd_W: np.ndarray, time_ahead_s: np.ndarray,
                   ground_z: np.ndarray) -> np.ndarray:
        sw = self.params.swing
        return swing.footholds(p_hip_W=obs.p_hip_W, v_W=x[9:12], v_cmd_W=v_cmd_W, time_ahead_s=time_ahead_s,
                               stance_s=self.gait.stance_ticks * self.tick_s, gain_s=sw.raibert_gain_s,
                               max_offset_m=sw.foothold_max_offset_m, ground_z_m=ground_z)

    def _solve_mpc(self, x0: np.ndarray, x_ref: np.ndarray, r_W: np.ndarray, contacts: np.ndarray) -> None:
        """Solve the MPC on the inputs tick_kernel.mpc_problem wrote (x0 (13,), x_ref (N, 12),
        r_W (N, 4, 3), contacts (N, 4) bool) and keep its first step's forces in the state."""
        st = self.state
        sol = self.mpc.solve(x0=x0, x_ref=x_ref, r_W=r_W, contacts=contacts, yaw=st.yaw_des_rad, q_diag=self.q_diag)
        st.forces_W = sol.forces_W[0]
        st.mpc_failures = self.mpc.failures
        st.last_status = sol.status
        st.last_ok = sol.ok
        st.last_solve_s = sol.solve_s


class BoundTick:
    """One control tick of a controller bound to an observation, output buffers and a command.

    ``bound(tick)`` runs the tick (two compiled calls, quad.control.tick_kernel, around the MPC
    solve of every ticks_per_mpc-th tick) and returns whether the MPC was solved at it.

    In-place contract. Read at every call: the contents of ``obs``'s arrays (its record ``packed``
    if they are views of it, else the arrays themselves, copied into a record of the runner's;
    obs.tick is not read), of ``v_cmd_W`` (3,) (commanded COM velocity, world frame, m/s; z
    ignored: a caller may write a new command into it before every call), the controller's
    ``q_diag`` (:meth:`LocomotionController.set_q`) and its ControllerState's memory record
    (desired xy and yaw, plan forces, lift-off points, last contacts). Written at every call:
    every array of ``buf``, that memory record and the state's counters, the controller's
    wbic_failures. Gains are the controller's records, fixed at its construction. The objects
    themselves are bound: replacing one (a new observation, buffer or command array, or a
    reset() of the controller, which makes a new state) needs a new bind; a call after a reset
    raises. The kernels' arguments, the arrays tick_kernel.mpc_problem writes the MPC's inputs
    into, and the kernels' compiled entry points (quad.control.compiled.bind_kernel) are made
    here once.

    A runner that joins the kernels with its own compiled work (quad.sim.loop_kernels) calls, per
    tick, tick_kernel.begin_tick(tick, *begin_args), :meth:`solve_mpc` at every ticks_per_mpc-th
    tick, then tick_kernel.end_tick(*end_args) (counting a False in the controller's
    wbic_failures): what ``bound(tick)`` does, when obs is packed (``copies_observation`` False).
    """

    def __init__(self, controller: LocomotionController, obs: Observation, buf: TickBuffers, v_cmd_W: np.ndarray,
                 plain_dispatch: bool | None):
        if controller.use_wbic and obs.M is None:
            raise ValueError("control.stance = wbic needs observations with the mass matrix (observe(whole_body=True))")
        nv = buf.qdd.size
        if not _packed_buffers(buf):
            raise ValueError("bind: buf must come from TickBuffers.empty (its arrays views of buf.packed)")
        v_cmd_W = np.asarray(v_cmd_W)
        if v_cmd_W.shape != (3,) or v_cmd_W.dtype != np.float64:
            raise ValueError(f"bind: v_cmd_W must be a float64 array (3,), got {v_cmd_W!r}")
        self.controller, self.obs, self.buf, self.v_cmd_W = controller, obs, buf, v_cmd_W
        self._state = st = controller.state
        # The observation the kernels read: obs itself, or a packed copy refilled every call.
        self._copy = None if _packed_observation(obs, nv) else empty_observation(nv)
        packed_obs = obs if self._copy is None else self._copy
        self.copies_observation = self._copy is not None
        self._packed_obs = packed_obs
        self.begin_args = (packed_obs.packed, buf.packed, st.memory, controller.leg_gains, v_cmd_W)
        self.end_args = (controller.use_wbic, packed_obs.packed, buf.packed, st.memory, controller.leg_gains,
                         controller.wbic_gains, v_cmd_W)
        # The MPC's inputs, written by tick_kernel.mpc_problem at every solve: x0, x_ref, r_W, contacts.
        n, cfg = controller.params.mpc.horizon_steps, controller.params.mpc
        self._mpc_inputs = (np.empty(13), np.empty((n, 12)), np.empty((n, 4, 3)), np.empty((n, 4), dtype=bool))
        self._problem_args = (packed_obs.packed, buf.packed, st.memory, controller.leg_gains, v_cmd_W,
                              controller.ticks_per_mpc, cfg.step_s, STANDARD_GRAVITY_MPS2, *self._mpc_inputs)
        self._begin = bind_kernel(tick_kernel.begin_tick, (0, *self.begin_args), plain=plain_dispatch)
        self._end = bind_kernel(tick_kernel.end_tick, self.end_args, plain=plain_dispatch)
        self._problem = bind_kernel(tick_kernel.mpc_problem, (0, *self._problem_args), plain=plain_dispatch)

    def __call__(self, tick: int) -> bool:
        controller = self.controller
        if controller.state is not self._state:
            raise RuntimeError("BoundTick: the controller was reset since bind(); bind again")
        if self._copy is not None:
            _copy_observation(self.obs, self._copy)
        self._begin(tick, *self.begin_args)
        solved = tick % controller.ticks_per_mpc == 0
        if solved:
            self.solve_mpc(tick)
        if not self._end(*self.end_args):
            controller.wbic_failures += 1
        return solved

    def solve_mpc(self, tick: int) -> None:
        """Build the MPC's inputs at ``tick`` (tick_kernel.mpc_problem, from the packed observation
        and buffers, into arrays made at bind) and solve it (LocomotionController._solve_mpc)."""
        self._problem(tick, *self._problem_args)
        self.controller._solve_mpc(*self._mpc_inputs)


def empty_observation(nv: int, tick: int = 0) -> Observation:
    """An Observation of zeros with every field allocated (whole-body ones included), all of them
    views of one record (``packed``, quad.control.layout.OBSERVATION)."""
    packed = layout.new_record(layout.OBSERVATION, nv)
    return Observation(tick=tick, **layout.views(packed), packed=packed)


def _packed_observation(obs: Observation, nv: int) -> bool:
    """Whether every array of ``obs`` is the view of its ``packed`` record that quad.control.layout
    gives (not so after, say, dataclasses.replace of one field)."""
    if obs.packed is None or obs.packed.dtype != layout.record_dtype(layout.OBSERVATION, nv):
        return False
    return _views_of(obs, obs.packed)


def _packed_buffers(buf: TickBuffers) -> bool:
    """Whether every array of ``buf`` is the view of ``buf.packed`` of quad.control.layout."""
    return (buf.packed.dtype == layout.record_dtype(layout.TICK, buf.qdd.size)) and _views_of(buf, buf.packed)


def _views_of(obj, packed: np.ndarray) -> bool:
    return all(layout.is_view_of(getattr(obj, name), view) for name, view in layout.views(packed).items())


def _packed(obs: Observation, buf: TickBuffers) -> bool:
    """Whether the kernels can take ``obs``'s and ``buf``'s records as they are (no copy)."""
    return _packed_observation(obs, buf.qdd.size) and _packed_buffers(buf)


def _copy_observation(obs: Observation, into: Observation) -> None:
    """Write ``obs``'s arrays into the packed observation ``into`` (fields that are None: zeros)."""
    for name in layout.names(layout.OBSERVATION):
        value = getattr(obs, name)
        getattr(into, name)[...] = 0.0 if value is None else value
