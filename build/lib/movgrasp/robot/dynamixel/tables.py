"""XM430-W350 control table and register enums, as data.

Addresses, sizes and units are those of the ROBOTIS e-Manual, "XM430-W350-T/R",
section 2 "Control Table" (https://emanual.robotis.com/docs/en/dxl/x/xm430-w350/).
Registers below address 64 live in EEPROM and can only be written with torque off;
registers from 64 up live in RAM. The OpenManipulator-X (the paper's follower arm,
Sec. IV-A) uses this servo for all five joints.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


@dataclass(frozen=True)
class Register:
    """One control-table entry: byte address, size in bytes, and whether it is signed."""

    address: int
    size: int
    signed: bool = False
    eeprom: bool = False


#: e-Manual "XM430-W350", 2. Control Table (name -> register).
XM430_W350: dict[str, Register] = {
    # --- EEPROM area (2.2 "Control Table of EEPROM Area") ---
    "model_number": Register(0, 2, eeprom=True),
    "model_information": Register(2, 4, eeprom=True),
    "firmware_version": Register(6, 1, eeprom=True),
    "id": Register(7, 1, eeprom=True),
    "baud_rate": Register(8, 1, eeprom=True),
    "return_delay_time": Register(9, 1, eeprom=True),
    "drive_mode": Register(10, 1, eeprom=True),
    "operating_mode": Register(11, 1, eeprom=True),
    "secondary_id": Register(12, 1, eeprom=True),
    "protocol_type": Register(13, 1, eeprom=True),
    "homing_offset": Register(20, 4, signed=True, eeprom=True),
    "moving_threshold": Register(24, 4, eeprom=True),
    "temperature_limit": Register(31, 1, eeprom=True),
    "max_voltage_limit": Register(32, 2, eeprom=True),
    "min_voltage_limit": Register(34, 2, eeprom=True),
    "pwm_limit": Register(36, 2, eeprom=True),
    "current_limit": Register(38, 2, eeprom=True),
    "velocity_limit": Register(44, 4, eeprom=True),
    "max_position_limit": Register(48, 4, eeprom=True),
    "min_position_limit": Register(52, 4, eeprom=True),
    "shutdown": Register(63, 1, eeprom=True),
    # --- RAM area (2.3 "Control Table of RAM Area") ---
    "torque_enable": Register(64, 1),
    "led": Register(65, 1),
    "status_return_level": Register(68, 1),
    "registered_instruction": Register(69, 1),
    "hardware_error_status": Register(70, 1),
    "velocity_i_gain": Register(76, 2),
    "velocity_p_gain": Register(78, 2),
    "position_d_gain": Register(80, 2),
    "position_i_gain": Register(82, 2),
    "position_p_gain": Register(84, 2),
    "feedforward_2nd_gain": Register(88, 2),
    "feedforward_1st_gain": Register(90, 2),
    "bus_watchdog": Register(98, 1, signed=True),
    "goal_pwm": Register(100, 2, signed=True),
    "goal_current": Register(102, 2, signed=True),
    "goal_velocity": Register(104, 4, signed=True),
    "profile_acceleration": Register(108, 4),
    "profile_velocity": Register(112, 4),
    "goal_position": Register(116, 4, signed=True),
    "realtime_tick": Register(120, 2),
    "moving": Register(122, 1),
    "moving_status": Register(123, 1),
    "present_pwm": Register(124, 2, signed=True),
    "present_current": Register(126, 2, signed=True),
    "present_velocity": Register(128, 4, signed=True),
    "present_position": Register(132, 4, signed=True),
    "velocity_trajectory": Register(136, 4, signed=True),
    "position_trajectory": Register(140, 4, signed=True),
    "present_input_voltage": Register(144, 2),
    "present_temperature": Register(146, 1),
}

#: Size of the control table in bytes (last register 146, 1 byte).
CONTROL_TABLE_SIZE = 147

#: e-Manual 2.2.1 "Model Number": value the servo reports in ping and at address 0.
MODEL_NUMBERS: dict[int, str] = {
    1020: "XM430-W350",
    1030: "XM430-W210",
    1060: "XL430-W250",
    1200: "XL330-M288",
    1190: "XL330-M077",
    1120: "XM540-W270",
}
XM430_W350_MODEL_NUMBER = 1020

#: e-Manual 2.4.22 "Present Position": one revolution is 4096 ticks; in position
#: control mode the goal must lie in 0..4095 (2048 is the horn's centre).
TICKS_PER_REVOLUTION = 4096
POSITION_MODE_RANGE = (0, 4095)

#: e-Manual 2.4.12 "Goal Current": 2.69 mA per unit.
CURRENT_UNIT_MA = 2.69


class OperatingMode(enum.IntEnum):
    """e-Manual 2.2.6 "Operating Mode" (address 11)."""

    CURRENT = 0
    VELOCITY = 1
    POSITION = 3
    EXTENDED_POSITION = 4
    CURRENT_BASED_POSITION = 5
    PWM = 16


class DriveMode(enum.IntFlag):
    """e-Manual 2.2.5 "Drive Mode" (address 10), bit flags."""

    REVERSE = 0x01
    #: Bit 2: Profile Velocity (112) and Profile Acceleration (108) are times in ms
    #: instead of rates, so each goal is reached in exactly Profile Velocity ms.
    TIME_BASED_PROFILE = 0x04
    TORQUE_ON_BY_GOAL_UPDATE = 0x08


class TorqueEnable(enum.IntEnum):
    """e-Manual 2.4.1 "Torque Enable" (address 64)."""

    OFF = 0
    ON = 1


#: e-Manual 2.4.6 "Hardware Error Status" (address 70), bit -> meaning.
HARDWARE_ERRORS: dict[int, str] = {
    0x01: "input voltage error",
    0x04: "overheating",
    0x08: "motor encoder error",
    0x10: "electrical shock",
    0x20: "overload",
}

#: e-Manual 2.2.4 "Baud Rate" (address 8): register value -> bit/s.
BAUD_RATES: dict[int, int] = {
    0: 9_600,
    1: 57_600,
    2: 115_200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}


def describe_hardware_error(status: int) -> str:
    """Human-readable list of the bits set in Hardware Error Status."""
    names = [name for bit, name in HARDWARE_ERRORS.items() if status & bit]
    return ", ".join(names) if names else f"unknown bits 0x{status:02x}"


def model_name(number: int) -> str:
    return MODEL_NUMBERS.get(number, "unknown model")
