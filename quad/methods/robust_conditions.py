"""The fixed disturbance conditions of robust.validate, in report order, and the paired rollouts under
them (stages robust_validate and robust_offset)."""

from __future__ import annotations

from collections.abc import Callable

from quad.compare.paired_runs import Run, with_noise
from quad.config import Params
from quad.sim.disturbance import with_disturbance


def conditions(params: Params) -> list[tuple[str, dict]]:
    """(name, sim.disturbance fields but the offset) of every condition, in report order."""
    v = params.robust.validate
    push = {"push_time_s": v.push_time_s, "push_duration_s": params.robust.disturbances.push.duration_s,
            "push_random_direction": True}
    out: list[tuple[str, dict]] = [("nominal", {})]
    out += [(f"payload {kg:g} kg", {"payload_kg": kg}) for kg in v.payload_kg]
    out += [(f"friction {mu:g}", {"friction_coefficient": mu}) for mu in v.friction_coefficient]
    out += [(f"push {ns:g} N s", {"push_impulse_Ns": ns, **push}) for ns in v.push_impulse_Ns]
    out.append((f"payload {v.combined_payload_kg:g} kg + friction {v.combined_friction_coefficient:g}",
                {"payload_kg": v.combined_payload_kg, "friction_coefficient": v.combined_friction_coefficient}))
    out.append((f"payload {v.combined_payload_kg:g} kg + push {v.combined_push_impulse_Ns:g} N s",
                {"payload_kg": v.combined_payload_kg, "push_impulse_Ns": v.combined_push_impulse_Ns, **push}))
    return out


def condition_runs(params: Params, commands: list[tuple[float, float]], seeds: int, seed_of: Callable[[int], int],
                   payload_offset_of: Callable[[int], tuple[float, float, float]],
                   methods: Callable[[tuple[float, float]], list[tuple[str, dict]]]) -> list[Run]:
    """Every (condition, command, seed, method) rollout, in that order, of robust.validate.duration_s
    with its initial joint noise. Seed j simulates with seed_of(j) and carries the payload offset
    payload_offset_of(j) (where the condition has a payload) and the same push direction for every
    method; methods(command) -> [(name, the Run fields that give its Q: q or schedule)]."""
    v = params.robust.validate
    base = with_noise(params, v.initial_joint_noise_rad)
    runs = []
    for name, fields in conditions(params):
        for command in commands:
            labels = (("condition", name), ("vx", command[0]), ("vy", command[1]))
            for j in range(seeds):
                offset = payload_offset_of(j) if fields.get("payload_kg", 0) > 0 else (0.0, 0.0, 0.0)
                disturbed = with_disturbance(base, **fields, payload_offset_B_m=offset)
                for method, how in methods(command):
                    runs.append(Run(params=disturbed, method=method, seed_index=j, seed=seed_of(j),
                                    duration_s=v.duration_s, labels=labels, command=command, **how))
    return runs
