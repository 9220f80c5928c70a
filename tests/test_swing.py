import numpy as np

from quad.control import swing


def test_trajectory_endpoints_apex_and_velocity():
    rng = np.random.default_rng(0)
    p0 = rng.normal(size=(4, 3)) * 0.1
    p1 = p0 + rng.normal(size=(4, 3)) * 0.1
    p1[:, 2] = p0[:, 2]
    T, apex = 0.117, 0.07
    start, v_start = swing.trajectory(p_start_W=p0, p_end_W=p1, progress=np.zeros(4), swing_s=T, apex_m=apex)
    end, v_end = swing.trajectory(p_start_W=p0, p_end_W=p1, progress=np.ones(4), swing_s=T, apex_m=apex)
    mid, v_mid = swing.trajectory(p_start_W=p0, p_end_W=p1, progress=np.full(4, 0.5), swing_s=T, apex_m=apex)
    np.testing.assert_allclose(start, p0)
    np.testing.assert_allclose(end, p1)
    np.testing.assert_allclose(mid[:, 2], p0[:, 2] + apex)
    np.testing.assert_allclose(v_start, 0.0, atol=1e-12)
    np.testing.assert_allclose(v_end, 0.0, atol=1e-12)
    np.testing.assert_allclose(v_mid[:, 2], 0.0, atol=1e-12)
    # Velocity is the time derivative of position (finite differences).
    s = np.linspace(0.01, 0.99, 50)
    h = 1e-6
    for si in s:
        pa, va = swing.trajectory(p_start_W=p0, p_end_W=p1, progress=np.full(4, si), swing_s=T, apex_m=apex)
        pb, _ = swing.trajectory(p_start_W=p0, p_end_W=p1, progress=np.full(4, si + h), swing_s=T, apex_m=apex)
        np.testing.assert_allclose((pb - pa) / (h * T), va, rtol=1e-4, atol=1e-4)


def test_foothold_raibert():
    hip = np.array([[0.2, 0.14, 0.0], [0.2, -0.14, 0.0], [-0.2, 0.14, 0.0], [-0.2, -0.14, 0.0]])
    v_cmd = np.array([0.5, 0.0, 0.0])
    v = np.array([0.6, 0.1, 0.0])
    p = swing.footholds(p_hip_W=hip, v_W=v, v_cmd_W=v_cmd, time_ahead_s=np.full(4, 0.1), stance_s=0.117,
                        gain_s=0.03, max_offset_m=0.15, ground_z_m=np.full(4, 0.02))
    expected_dx = 0.5 * 0.1 + 0.5 * 0.117 / 2 + 0.03 * 0.1
    np.testing.assert_allclose(p[:, 0] - hip[:, 0], expected_dx)
    np.testing.assert_allclose(p[:, 1] - hip[:, 1], 0.03 * 0.1)
    np.testing.assert_allclose(p[:, 2], 0.02)
    far = swing.footholds(p_hip_W=hip, v_W=v * 100, v_cmd_W=v_cmd, time_ahead_s=np.zeros(4), stance_s=0.117,
                          gain_s=0.03, max_offset_m=0.15, ground_z_m=np.zeros(4))
    assert np.all(np.abs(far[:, :2] - hip[:, :2]) <= 0.15 + 1e-12)


def test_pd_force_pulls_towards_target():
    R = np.eye(3)
    f = swing.pd_force(p_des_W=np.ones((4, 3)) * 0.01, v_des_W=np.zeros((4, 3)), p_W=np.zeros((4, 3)),
                       v_W=np.zeros((4, 3)), R_WB=R, kp_B=np.array([700, 700, 150.0]), kd_B=np.full(3, 7.0))
    np.testing.assert_allclose(f, np.tile([7.0, 7.0, 1.5], (4, 1)))
