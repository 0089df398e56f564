"""The verification cases, grouped by the physical law they check, and :data:`CHECKS`, their
table in the order ``tetheropt validate`` prints it."""

from __future__ import annotations

from typing import Callable

from ..check import Check
from .momentum import check_momentum_linear, check_momentum_angular, check_momentum_angular_frictionless
from .energy import (
    check_energy_conservative,
    check_energy_conservative_nodes,
    check_energy_audit,
    check_energy_audit_physical,
    check_energy_audit_nodes,
)
from .tether import (
    check_slack_time,
    check_slack_time_damped,
    check_tension_wave,
    check_compression_force_free,
)
from .hcw import check_hcw_drift
from .contact import (
    check_restitution_calibrated,
    check_restitution_flores,
    check_restitution_lankarani_nikravesh,
    check_segment_once,
)
from .friction import (
    check_sliding_friction,
    check_friction_stick,
    check_friction_slide,
    check_rolling_sphere,
)
from .grip import (
    check_grip_follow,
    check_grip_release,
    check_grip_landing,
    check_grip_limits,
)
from .reels import (
    check_reel_momentum_mass,
    check_reel_audit,
    check_reel_clutch,
    check_reel_stall,
    check_reel_split_merge_stable,
    check_reel_restart,
)
from .time_step import check_dt_bound
from .momentum import clear_cache as _clear_momentum

__all__ = ["CHECKS", "clear_caches"]

CHECKS: dict[str, Callable[[], Check]] = {
    "momentum_linear": check_momentum_linear,
    "momentum_angular": check_momentum_angular,
    "momentum_angular_frictionless": check_momentum_angular_frictionless,
    "energy_conservative": check_energy_conservative,
    "energy_conservative_nodes": check_energy_conservative_nodes,
    "energy_audit": check_energy_audit,
    "energy_audit_nodes": check_energy_audit_nodes,
    "energy_audit_physical": check_energy_audit_physical,
    "slack_time": check_slack_time,
    "slack_time_damped": check_slack_time_damped,
    "tension_wave": check_tension_wave,
    "hcw_drift": check_hcw_drift,
    "restitution_calibrated": check_restitution_calibrated,
    "restitution_flores": check_restitution_flores,
    "restitution_lankarani_nikravesh": check_restitution_lankarani_nikravesh,
    "sliding_friction": check_sliding_friction,
    "compression_force_free": check_compression_force_free,
    "grip_follow": check_grip_follow,
    "grip_release": check_grip_release,
    "grip_landing": check_grip_landing,
    "grip_limits": check_grip_limits,
    "friction_stick": check_friction_stick,
    "friction_slide": check_friction_slide,
    "rolling_sphere": check_rolling_sphere,
    "segment_once": check_segment_once,
    "reel_momentum_mass": check_reel_momentum_mass,
    "reel_audit": check_reel_audit,
    "reel_clutch": check_reel_clutch,
    "reel_stall": check_reel_stall,
    "reel_split_merge_stable": check_reel_split_merge_stable,
    "reel_restart": check_reel_restart,
    "dt_bound": check_dt_bound,
}


def clear_caches() -> None:
    """Forget the runs cases share within one :func:`~tetheropt.validation.run_checks` call."""
    _clear_momentum()
