"""The fixed disturbance conditions of robust.validate, in report order (stages robust_validate and
robust_offset)."""

from __future__ import annotations

from quad.config import Params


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
