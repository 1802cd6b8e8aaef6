"""What a UR controller reports about itself: its robot, safety and runtime modes, and
the generations the fake impersonates (versions, frame, robot type codes, serial number).

``tools.fakeur.robot.FakeRobot`` keeps the modes; its dashboard, primary and RTDE ports
report them in these codes.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from tools.fakeur.interpreter import STEP_CB3, STEP_E_SERIES


class RobotMode(enum.IntEnum):
    """UR's robot modes (RTDE ``robot_mode``, dashboard ``robotmode``)."""

    NO_CONTROLLER = -1
    DISCONNECTED = 0
    CONFIRM_SAFETY = 1
    BOOTING = 2
    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5
    BACKDRIVE = 6
    RUNNING = 7
    UPDATING_FIRMWARE = 8


class SafetyMode(enum.IntEnum):
    """UR's safety modes (RTDE ``safety_mode``, dashboard ``safetymode``)."""

    NORMAL = 1
    REDUCED = 2
    PROTECTIVE_STOP = 3
    RECOVERY = 4
    SAFEGUARD_STOP = 5
    SYSTEM_EMERGENCY_STOP = 6
    ROBOT_EMERGENCY_STOP = 7
    VIOLATION = 8
    FAULT = 9


class RuntimeState(enum.IntEnum):
    """UR's program runtime states (RTDE ``runtime_state``)."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


@dataclass(frozen=True, slots=True)
class Controller:
    """What a controller generation reports about itself.

    ``version`` is (major, minor, bugfix, build) as RTDE's ``v`` reply gives it;
    ``polyscope`` the dashboard's ``PolyscopeVersion`` text; ``step`` the frame [s].
    """

    series: str
    version: tuple[int, int, int, int]
    polyscope: str
    step: float  # [s]
    build_date: str


#: The two controller generations the fake impersonates (versions of released software;
#: the build dates are illustrative, *unverified*).
CB3 = Controller("CB3", (3, 15, 7, 106331), "URSoftware 3.15.7.106331 (Sep 16 2021)",
                 STEP_CB3, "16-09-2021, 09:00:00")  # fmt: skip
E_SERIES = Controller("e-Series", (5, 11, 1, 108318), "URSoftware 5.11.1.108318 (Jan 03 2022)",
                      STEP_E_SERIES, "03-01-2022, 09:00:00")  # fmt: skip


def controller_of(model: str) -> Controller:
    """The controller generation of a UR model name: e-Series for UR3e..UR16e, else CB3."""
    return E_SERIES if model.lower().endswith("e") else CB3


#: UR's robotType codes in the primary port's configuration data, by family.
ROBOT_TYPES = {"UR3": 3, "UR5": 5, "UR10": 7, "UR16": 8}

#: The serial number the dashboard reports (a fake one, all digits as UR's are).
SERIAL_NUMBER = "20000000001"
