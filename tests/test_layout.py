"""The packed records (quad.control.layout, quad.control.gains): derived from one table each, read
by name, and every gain reaching the behaviour it is named after."""

import dataclasses
import math

import numpy as np
import pytest

from quad.config import q_from_set
from quad.control import gains, layout, tick_kernel
from quad.control.locomotion import LocomotionController, TickBuffers
from quad.control.pyramid import project_force
from quad.control.types import Observation
from quad.reference.locomotion import reference_leg_control
from quad.reference.wbic import Wbic, WbicInput
from quad.sim.rollout import observe, standing_robot

TABLES = {"OBSERVATION": layout.OBSERVATION, "TICK": layout.TICK, "MEMORY": layout.MEMORY,
          "LEG_GAINS": gains.LEG_GAINS, "WBIC_GAINS": gains.WBIC_GAINS}


@pytest.mark.parametrize("name", TABLES)
def test_size_and_views_come_from_the_table(name):
    """Each field sits right after the one before it (table order, no padding), with the table's
    shape and dtype; the views cover the record's bytes exactly once; writing a view writes the
    record at that field's offset."""
    table, nv = TABLES[name], 18
    record = layout.new_record(table, nv)
    assert record.dtype.itemsize == layout.size_bytes(table, nv)
    offset = 0
    views = layout.views(record)
    assert tuple(views) == layout.names(table)
    base = record.__array_interface__["data"][0]
    for field, shape, dt in layout.entries(table):
        view = views[field]
        assert view.shape == layout.shape_of(shape, nv), field
        assert view.__array_interface__["data"][0] - base == offset, field
        assert view.dtype == (np.bool_ if dt == layout.FLAG else dt), field
        offset += math.prod(view.shape) * dt.itemsize
        view.reshape(-1).view(np.uint8)[:] = 255
    assert offset == record.dtype.itemsize
    assert (record.view(np.uint8) == 255).all()    # every byte belongs to a field
    assert views[layout.names(table)[-1]].base is not None   # views, not copies


def test_the_dataclasses_are_the_tables():
    obs_fields = [f.name for f in dataclasses.fields(Observation) if f.name not in ("tick", "packed")]
    assert tuple(obs_fields) == layout.names(layout.OBSERVATION)
    tick_fields = [f.name for f in dataclasses.fields(TickBuffers) if f.name != "packed"]
    assert tuple(tick_fields) == layout.names(layout.TICK)


def test_filled_names_every_field_or_fails():
    with pytest.raises(ValueError, match="kd_N_s_per_m"):
        layout.filled(gains.LEG_GAINS, {n: 0 for n in layout.names(gains.LEG_GAINS) if n != "kd_N_s_per_m"})


def _reordered(table):
    """The table with its fields in reverse order (flags kept last: they are 1 byte each)."""
    flags = tuple(e for e in table if len(e) > 2 and np.dtype(e[2]) == layout.FLAG)
    return tuple(reversed([e for e in table if e not in flags])) + flags


def test_a_reordered_table_changes_nothing(params, monkeypatch):
    """The kernels read fields by name: with the observation's, tick buffers' and memory's tables
    in another order (so every offset moves) the controller gives the same bytes, field by field."""
    robot, data = standing_robot(params)
    q = np.array(q_from_set(params, "reference"))
    runs = []
    for reorder in (False, True):
        if reorder:
            for name in ("OBSERVATION", "TICK", "MEMORY"):
                monkeypatch.setattr(layout, name, _reordered(getattr(layout, name)))
        robot, data = standing_robot(params)
        obs = observe(robot, data, 0, whole_body=True)
        assert (obs.packed.dtype.names[0] == "qvel") == reorder
        ctrl = LocomotionController(params, q_diag=q, robot=robot)
        runs.append([ctrl.step(dataclasses.replace(obs, tick=t), np.array([0.4, -0.2])) for t in range(14)])
    for a, b in zip(*runs, strict=True):
        for field in dataclasses.fields(a):
            assert np.asarray(getattr(a, field.name)).tobytes() == np.asarray(getattr(b, field.name)).tobytes(), \
                field.name


@pytest.fixture(scope="module")
def captured(params):
    """end_tick's inputs at a few ticks of a WBIC walk, each with stance and swing legs."""
    from tick_capture import capture_end_tick

    _, calls = capture_end_tick(params.with_stance("wbic"), q_diag=np.array(q_from_set(params, "manual")),
                                command_xy=(0.5, 0.2), duration_s=0.5, every=11)
    chosen = [c for c in calls if c["contact"].any() and not c["contact"].all()][:6]
    assert len(chosen) == 6
    return chosen


def _records(call, nv):
    from tick_capture import MEMORY_AS, TICK_AS_OUTS

    obs = layout.filled(layout.OBSERVATION, {k: call[k] for k in layout.names(layout.OBSERVATION)}, nv)
    buf = layout.filled(layout.TICK, {k: call[v] for k, v in TICK_AS_OUTS.items()}, nv)
    mem = layout.filled(layout.MEMORY, {k: call[v] for k, v in MEMORY_AS.items()})
    return obs, buf, mem


def _replace(params, path, value):
    """params with the leaf at ``path`` ("swing.apex_height_m") replaced."""
    head, _, rest = path.partition(".")
    if not rest:
        return dataclasses.replace(params, **{head: value})
    return dataclasses.replace(params, **{head: _replace(getattr(params, head), rest, value)})


# Each leg gain with the config entry it holds and a changed value; the other fields of LEG_GAINS
# (the tick, the gait's ticks, desired height, COM offset, clamp: they also change the gait or the
# body state) are read by begin_tick and mpc_problem, checked against their references along
# whole rollouts in test_rollout.py.
LEG_CHANGES = {
    "raibert_gain_s": ("swing.raibert_gain_s", 0.11),
    "foothold_max_offset_m": ("swing.foothold_max_offset_m", 0.01), "apex_height_m": ("swing.apex_height_m", 0.15),
    "kd_N_s_per_m": ("stance.kd_N_s_per_m", 40.0),
    "joint_damping_Nms_per_rad": ("robot.joint_damping_Nms_per_rad", 3.5),
    "kp_B_N_per_m": ("swing.kp_B_N_per_m", (900.0, 700.0, 500.0)),
    "kd_B_Ns_per_m": ("swing.kd_B_Ns_per_m", (30.0, 20.0, 10.0)),
}


@pytest.mark.parametrize("field", LEG_CHANGES)
def test_each_leg_gain_reaches_its_behaviour(params, captured, field):
    """A leg gain changed alone in the config changes the compiled leg control, and in the same way
    as the numpy reference (swing.py + stance.py reading the config by name): a kernel reading one
    gain where another is meant (stance damping for joint damping, say) fails here."""
    robot, data = standing_robot(params)
    jtf = params.with_stance("jtf")
    path, value = LEG_CHANGES[field]
    changed = _replace(jtf, path, value)
    before, after = (layout.views(gains_of(p, robot))[field].tobytes() for p in (jtf, changed))
    assert before != after
    moved = False
    for call in captured:
        outs = {}
        for p in (jtf, changed):
            ctrl = LocomotionController(p, q_diag=np.ones(12), robot=robot)
            ctrl.reset(observe(robot, data, 0))
            obs, buf, mem = _records(call, robot.model.nv)
            tick_kernel.end_tick(False, obs, buf, mem, ctrl.leg_gains, ctrl.wbic_gains, call["v_cmd_W"])
            ctrl.state.liftoff_W = call["liftoff_W"]
            o = Observation(tick=0, **layout.views(obs), packed=obs)
            tau, p_des, foothold = reference_leg_control(ctrl, o, call["v_cmd_W"], call["x"],
                                                         layout.views(buf)["forces_mpc_W"], call["since_touchdown"])
            b = layout.views(buf)
            np.testing.assert_allclose(b["tau_Nm"], tau, rtol=1e-9, atol=1e-9, err_msg=field)
            np.testing.assert_allclose(b["p_foot_des_W"], p_des, rtol=1e-9, atol=1e-12, err_msg=field)
            np.testing.assert_allclose(b["foothold_W"], foothold, rtol=1e-9, atol=1e-12, err_msg=field)
            outs[p is changed] = buf.tobytes()
        moved |= outs[True] != outs[False]
    assert moved, f"{field}: changing it changed nothing"


def gains_of(p, robot):
    return LocomotionController(p, q_diag=np.ones(12), robot=robot).leg_gains


def _wbic_input(call, clamp_m):
    from tick_capture import clamped_com_target

    return WbicInput(M=call["M"], h=call["h"], J_foot=call["J_foot_W"], qd=call["qvel"], R_WB=call["R_WB"],
                     p_com_W=call["x"][3:6], v_com_W=call["x"][9:12], com_W=call["com_W"], w_W=call["w_W"],
                     contact=call["contact"], forces_W=call["out_forces_mpc_W"], rpy_des=call["ref"][0:3],
                     p_com_des_W=clamped_com_target(call, clamp_m), v_com_des_W=call["ref"][9:12],
                     p_foot_W=call["p_foot_W"], v_foot_W=call["v_foot_W"], p_foot_des_W=call["out_p_des_W"],
                     v_foot_des_W=call["out_v_des_W"], q_leg=call["q"], qd_plan=call["out_qd_plan"])


# Each WBIC gain (stance.wbic entry or Wbic argument) with a changed value. Not here: pinv_damping
# (only the near-singular general_stack uses it: test_wbic's stack test), max_qp_iterations, and
# the dof indices free_dof, leg_dof (the model's; the kernel equals the reference only if right).
WBIC_CHANGES = {
    "kp_orientation": 10.0, "kd_orientation": 10.0, "kp_position": 3.0, "kd_position": 3.0, "kp_swing": 3.0,
    "kd_swing": 3.0, "weight_reaction_force": 30.0, "weight_floating_base": 30.0, "kp_joint_Nm_per_rad": 5.0,
    "kd_joint_Nms_per_rad": 5.0, "joint_damping_Nms_per_rad": 5.0, "torque_limit_Nm": 0.3,
    "friction_coefficient": 0.3, "force_z_max_N": 0.6, "force_z_min_N": None,
}


@pytest.mark.parametrize("field", WBIC_CHANGES)
def test_each_wbic_gain_reaches_its_behaviour(params, captured, field):
    """A WBIC gain scaled alone changes the compiled WBIC by more than twice the tolerance it is
    held to against the numpy + OSQP reference (so a kernel that ignored it would fail), and the
    two still agree. The MPC forces are first put in the (changed) pyramid, as the MPC would."""
    robot, _ = standing_robot(params)
    mpc = params.mpc
    base = dict(mu=mpc.friction_coefficient, fz_min=mpc.force_z_min_N, fz_max=mpc.force_z_max_N,
                damping_Nms_per_rad=params.robot.joint_damping_Nms_per_rad, torque_limit_Nm=robot.torque_limit_Nm,
                free_dof=robot.free_dof, leg_dof=robot.dof_idx)
    inputs = [_wbic_input(c, mpc.position_error_clamp_m) for c in captured]
    top_fz = max(float(x.forces_W[:, 2].max()) for x in inputs)
    cfg, kw, factor = params.stance.wbic, dict(base), WBIC_CHANGES[field]
    argument = {"friction_coefficient": "mu", "force_z_max_N": "fz_max", "force_z_min_N": "fz_min",
                "joint_damping_Nms_per_rad": "damping_Nms_per_rad", "torque_limit_Nm": "torque_limit_Nm"}
    if field == "force_z_min_N":
        kw["fz_min"] = 0.5 * top_fz                      # lifts the lighter stance forces
    elif field == "force_z_max_N":
        kw["fz_max"] = factor * top_fz                   # caps the heavier ones
    elif field in argument:
        kw[argument[field]] = np.asarray(kw[argument[field]]) * factor
    else:
        cfg = dataclasses.replace(cfg, **{field: tuple(np.asarray(getattr(cfg, field)) * factor)
                                          if isinstance(getattr(cfg, field), tuple) else getattr(cfg, field) * factor})
    plain, changed = Wbic(params.stance.wbic, **base), Wbic(cfg, **kw)
    for i, x in enumerate(inputs):
        f = x.forces_W.ravel().copy()
        for leg in np.flatnonzero(x.contact):
            project_force(f, 3 * leg, True, kw["mu"], kw["fz_min"], kw["fz_max"])
        inputs[i] = dataclasses.replace(x, forces_W=f.reshape(4, 3))
    tau_tol, f_tol = 0.05, 2e-3 * mpc.force_z_max_N
    moved = 0.0
    for x in inputs:
        a, b, ref = plain.solve(x), changed.solve(x), changed.solve_reference(x)
        np.testing.assert_allclose(b.tau_Nm, ref.tau_Nm, atol=tau_tol, err_msg=field)
        np.testing.assert_allclose(b.forces_W, ref.forces_W, atol=f_tol, err_msg=field)
        moved = max(moved, np.abs(b.tau_Nm - a.tau_Nm).max() / tau_tol, np.abs(b.forces_W - a.forces_W).max() / f_tol)
    assert moved > 2.0, f"{field}: changing it moved the output by only {moved:.1f} tolerances"
