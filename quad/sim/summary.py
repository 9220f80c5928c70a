"""One-rollout summary: what `quad sim --json` prints and the walking acceptance checks."""

from __future__ import annotations

import dataclasses

import numpy as np

from quad.config import STATE_NAMES, Params
from quad.metrics import composite_norm, error_norms
from quad.sim.rollout import RolloutResult


@dataclasses.dataclass(frozen=True)
class WalkCriteria:
    """Walking acceptance over the second half of a rollout (the issue's figures)."""

    velocity_tol_mps: float = 0.1
    height_tol_m: float = 0.03
    max_tilt_rad: float = 0.15


def summarize(result: RolloutResult, params: Params) -> dict:
    """JSON-ready summary; velocities, height and tilt over the second half of the run."""
    half = len(result.time_s) // 2
    late = result.state[half:]
    norms = error_norms(result.mpc_state, result.mpc_reference)
    return {
        "stance": params.control.stance,
        "fell": bool(result.fell),
        "fall_time_s": result.fall_time_s,
        "duration_s": float(len(result.time_s) * params.sim.control_tick_s),
        "planned_duration_s": float(result.planned_duration_s),
        "mean_velocity": [float(v) for v in late[:, 9:11].mean(axis=0)],
        "mean_height": float(late[:, 5].mean()),
        "max_tilt": float(np.abs(late[:, 0:2]).max()),
        "desired_height": float(params.mpc.desired_height_m),
        "error_norms": {name: float(v) for name, v in zip(STATE_NAMES, norms, strict=True)},
        "composite": composite_norm(norms),
        "mpc_solve_ms_median": float(np.median(result.mpc_solve_s) * 1e3) if result.mpc_solve_s.size else None,
        "mpc_failures": int(result.mpc_failures),
        "wall_s": float(result.wall_s),
        "payload_kg": float(result.payload_kg[-1]) if result.payload_kg.size else 0.0,
        "load_estimate_kg": float(result.load_estimate_kg[-1]) if result.load_estimated and result.time_s.size
        else None,
        "adapt_mass": bool(params.mpc.adapt_mass),
        **(estimate_errors(result, params) if result.estimated_state is not None else {}),
    }


def estimate_errors(result: RolloutResult, params: Params) -> dict:
    """A rollout under the estimator: the base velocity's and height's RMS estimate errors, m/s and m,
    after the first gait cycle (the trot's start from a standstill slips the feet: docs/estimation.md),
    and the latency each way in ticks. Under truth: no such keys (summaries keep their bytes)."""
    after = slice(params.gait.cycle_segments * params.ticks_per_mpc, None)
    v_err = result.estimate_base_vel_W[after] - result.base_vel_W[after]
    z_err = result.estimate_base_pos_W[after, 2] - result.base_pos_W[after, 2]
    sensor_ticks, motor_ticks = params.latency_ticks()
    return {"estimation": params.estimation.mode,
            "estimate_velocity_rms_mps": float(np.sqrt(np.mean(np.sum(v_err ** 2, axis=1)))) if v_err.size else None,
            "estimate_height_rms_m": float(np.sqrt(np.mean(z_err ** 2))) if z_err.size else None,
            "latency_ticks": [sensor_ticks, motor_ticks]}


def walks(summary: dict, command_xy: tuple[float, float], criteria: WalkCriteria = WalkCriteria()) -> list[str]:
    """Reasons the run fails the walking criteria (empty when it passes)."""
    problems = []
    if summary["fell"]:
        problems.append(f"fell at {summary['fall_time_s']:.2f} s")
        return problems
    for axis, got, want in zip(("vx", "vy"), summary["mean_velocity"], command_xy, strict=True):
        if abs(got - want) > criteria.velocity_tol_mps:
            problems.append(f"mean {axis} {got:+.3f} vs {want:+.3f} m/s")
    if abs(summary["mean_height"] - summary["desired_height"]) > criteria.height_tol_m:
        problems.append(f"mean height {summary['mean_height']:.3f} vs {summary['desired_height']:.3f} m")
    if summary["max_tilt"] > criteria.max_tilt_rad:
        problems.append(f"max tilt {summary['max_tilt']:.3f} rad")
    return problems
