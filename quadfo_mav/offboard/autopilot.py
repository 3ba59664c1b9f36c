"""What differs between autopilots for an offboard client: mode numbers and how to read HEARTBEAT.

PX4 (``MAV_AUTOPILOT_PX4``): ``custom_mode = main << 16 | sub << 24`` (:mod:`quadfo_mav.mavlink.px4`); the
offboard mode is main 6, set with ``MAV_CMD_DO_SET_MODE(1, 6, 0)``; HOLD is ``(1, 4, 3)`` (what MAVSDK's
``offboard.stop()`` sends).

ArduPilot Copter (``MAV_AUTOPILOT_ARDUPILOTMEGA``): ``custom_mode`` is the mode number itself; GUIDED is 4
(attitude targets also in GUIDED_NOGPS, 20), LOITER 5, LAND 9. For normalised thrust to be read as thrust and
not as a climb rate, the vehicle needs ``GUID_OPTIONS`` bit 3 (value 8) set (MAVLINK.md); this client does
not change parameters, it says so in the plan.

Hover thrust: PX4 ``MPC_THR_HOVER``, ArduPilot ``MOT_THST_HOVER`` (both learned in flight by the autopilot's own
estimator while it controls altitude itself; ArduPilot does not learn it while a companion commands thrust).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..mavlink import px4

MAV_AUTOPILOT_ARDUPILOTMEGA = 3

MULTIROTOR_TYPES = {
    px4.MAV_TYPE_QUADROTOR: "quadrotor",
    13: "hexarotor",
    14: "octorotor",
    15: "tricopter",
}


@dataclass(frozen=True)
class Autopilot:
    name: str
    offboard_mode_params: tuple[float, float, float]
    """param1..3 of MAV_CMD_DO_SET_MODE that select the offboard (guided) mode."""
    hold_mode_params: tuple[float, float, float]
    offboard_custom_modes: tuple[int, ...]
    hover_thrust_param: str
    """The parameter holding the autopilot's hover-thrust estimate (normalised thrust that holds a hover)."""
    hover_thrust_learned: bool
    """Whether that estimate is learned while a companion commands thrust; if not, the client estimates it online
    from the value read (:mod:`.thrust_model`, ``adapt``)."""

    def is_offboard(self, custom_mode: int) -> bool:
        return int(custom_mode) in self.offboard_custom_modes

    def mode_name(self, custom_mode: int) -> str:
        if self.name == "PX4":
            return px4.mode_name_from_custom(custom_mode)
        return _ARDUCOPTER_MODES.get(int(custom_mode), f"MODE{int(custom_mode)}")


_ARDUCOPTER_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                     9: "LAND", 16: "POSHOLD", 17: "BRAKE", 20: "GUIDED_NOGPS"}

PX4 = Autopilot(
    name="PX4",
    offboard_mode_params=(float(px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(px4.MAIN_OFFBOARD), 0.0),
    hold_mode_params=(float(px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(px4.MAIN_AUTO), float(px4.SUB_AUTO_LOITER)),
    offboard_custom_modes=(px4.custom_mode(px4.MAIN_OFFBOARD, 0),),
    hover_thrust_param="MPC_THR_HOVER",
    hover_thrust_learned=True,  # mc_hover_thrust_estimator runs in every multicopter mode
)

ARDUPILOT = Autopilot(
    name="ArduPilot",
    offboard_mode_params=(float(px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 4.0, 0.0),
    hold_mode_params=(float(px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 5.0, 0.0),
    offboard_custom_modes=(4, 20),
    hover_thrust_param="MOT_THST_HOVER",
    hover_thrust_learned=False,  # MOT_HOVER_LEARN learns only while ArduPilot's own altitude controller flies
)

AUTOPILOTS = {px4.MAV_AUTOPILOT_PX4: PX4, MAV_AUTOPILOT_ARDUPILOTMEGA: ARDUPILOT}


def autopilot_of(heartbeat_autopilot: int) -> Autopilot | None:
    return AUTOPILOTS.get(int(heartbeat_autopilot))
