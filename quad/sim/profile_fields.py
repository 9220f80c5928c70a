"""The command profiles that stages walk, by the params field that names each, and their check.

Stage `check_params` runs :func:`check_profiles` on every field, the stages that walk them on their
own, so that a profile a stage would refuse stops the pipeline before any output is removed.
"""

from __future__ import annotations

from quad.config import ConfigError, Params
from quad.config.commands import check_gait_command
from quad.sim.profile import ProfileError, resolve


def profile_fields(params: Params) -> list[tuple[str, str, float]]:
    """(field, profile, its runs' length s) of every command profile a stage walks: profiles.names and
    profiles.payload_profile (stage profiles), adaptive.validate.profile (stage adaptive_validate)."""
    f, v = params.profiles, params.adaptive.validate
    return [*(("profiles.names", name, f.duration_s) for name in f.names),
            ("profiles.payload_profile", f.payload_profile, f.duration_s),
            ("adaptive.validate.profile", v.profile, v.profile_duration_s)]


def check_profiles(params: Params, prefix: str = "") -> None:
    """Each profile of :func:`profile_fields` whose field starts with ``prefix`` resolves (a built-in
    or a readable table), fits its runs, and holds commands that gait.kind follows (its knots: the
    command is linear between them); ConfigError naming the field otherwise."""
    for key, spec, duration_s in profile_fields(params):
        if not key.startswith(prefix):
            continue
        try:
            profile = resolve(spec, duration_s)
        except ProfileError as exc:
            raise ConfigError(f"{key}: {exc}") from None
        check_gait_command(params, [(float(vx), float(vy)) for vx, vy in profile.v_xy_mps], f"{key} {spec}")
