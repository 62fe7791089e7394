"""A Dynamixel Protocol 2.0 bus on ``dynamixel_sdk``: one port, a fixed set of servo IDs.

Per control step the arm needs exactly one *sync read* (present position of all five
joints, one instruction packet and five status packets) and one *sync write* (goal
position of all five joints, one packet, no reply) -- the same two transactions
LeRobot's Koch arm uses per step. Set-up writes (operating mode, profiles, torque) go
one servo at a time with a status reply, so a rejected write is reported with its ID.

Every failure raises :class:`movgrasp.errors.HardwareError` with one line that names
the port, the servo ID and what to check.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from movgrasp.errors import ConfigError, HardwareError
from movgrasp.robot.dynamixel.tables import (
    XM430_W350,
    XM430_W350_MODEL_NUMBER,
    Register,
    TorqueEnable,
    describe_hardware_error,
    model_name,
)

#: Baud rates ``dynamixel_sdk.PortHandler`` can set (port_handler.getCFlagBaud).
SUPPORTED_BAUDRATES = (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
    1000000, 1152000, 2000000, 2500000, 3000000, 3500000, 4000000,
)


@dataclass
class BusConfig:
    """One serial bus (conf/robot/hardware.yaml: ``follower`` / ``leader``)."""

    port: str = "/dev/ttyUSB0"          # serial device of the U2D2 (or similar) adapter
    baudrate: int = 1_000_000           # must equal the servos' Baud Rate register (3 = 1 Mbps)
    ids: tuple[int, ...] = (11, 12, 13, 14, 15)  # servo IDs of j1, j2, j3, j4, gripper
    model_number: int = XM430_W350_MODEL_NUMBER  # every servo must report this (1020 = XM430-W350)
    retries: int = 1                    # extra attempts of a transaction that got no valid status packet
    name: str = "follower"              # the config key, used in messages

    def __post_init__(self) -> None:
        self.ids = tuple(int(i) for i in self.ids)
        if not self.ids:
            raise ConfigError(f"{self.name}.ids is empty: list the servo IDs of j1..j4 and the gripper")
        if len(set(self.ids)) != len(self.ids):
            raise ConfigError(f"{self.name}.ids {list(self.ids)} has duplicates: every servo needs its own ID")
        for i in self.ids:
            if not 0 <= i <= 252:
                raise ConfigError(f"{self.name}.ids: {i} is not a valid Dynamixel ID (0..252)")
        if self.baudrate not in SUPPORTED_BAUDRATES:
            raise ConfigError(
                f"{self.name}.baudrate {self.baudrate} is not supported; allowed: "
                f"{', '.join(map(str, SUPPORTED_BAUDRATES))} (XM430 default 57600, this project uses 1000000)"
            )
        if self.retries < 0:
            raise ConfigError(f"{self.name}.retries must be >= 0, got {self.retries}")


def _sdk():
    try:
        import dynamixel_sdk
    except ImportError:  # pragma: no cover - the package is a dependency
        raise HardwareError(
            "the Dynamixel backend needs the 'dynamixel-sdk' package: pip install dynamixel-sdk"
        ) from None
    return dynamixel_sdk


def _to_bytes(value: int, size: int) -> list[int]:
    value = int(value) & ((1 << (8 * size)) - 1)
    return [(value >> (8 * k)) & 0xFF for k in range(size)]


def _signed(value: int, reg: Register) -> int:
    if reg.signed and value >= 1 << (8 * reg.size - 1):
        return value - (1 << (8 * reg.size))
    return value


@dataclass
class BusStats:
    """Counters of per-step transactions (checked by tests, printed in summaries)."""

    sync_reads: int = 0
    sync_writes: int = 0
    retries: int = field(default=0)


class DynamixelBus:
    """Protocol 2.0 bus of XM430 servos on one serial port.

    ``connect()`` opens the port, pings every ID and checks its model number;
    ``sync_read``/``sync_write`` are the per-step transactions; ``torque_off()`` is
    safe to call at any time, also after an interrupted transaction.
    """

    def __init__(self, config: BusConfig, table: dict[str, Register] = XM430_W350) -> None:
        self.config = config
        self.table = table
        self.stats = BusStats()
        self._port = None
        self._packet = None
        self._lock = threading.RLock()
        self._readers: dict[str, object] = {}
        self._writers: dict[str, object] = {}

    # ------------------------------------------------------------------ set-up
    @property
    def is_connected(self) -> bool:
        return self._port is not None

    @property
    def ids(self) -> tuple[int, ...]:
        return self.config.ids

    def _where(self) -> str:
        return f"{self.config.name} bus {self.config.port}"

    def connect(self, check_models: bool = True) -> None:
        """Open the port; ping every servo and check its model number."""
        if self.is_connected:
            return
        sdk = _sdk()
        port_name = self.config.port
        if port_name.startswith("/") and not os.path.exists(port_name):
            raise HardwareError(
                f"{self._where()}: serial port {port_name} does not exist: check that the USB adapter (U2D2) "
                f"is plugged in and powered, that it appears in /dev/serial/by-id/, and {self.config.name}.port "
                "in conf/robot/hardware.yaml"
            )
        port = sdk.PortHandler(port_name)
        try:
            opened = port.openPort()
        except Exception as exc:  # serial.SerialException, PermissionError, OSError
            raise HardwareError(
                f"{self._where()}: cannot open {port_name} ({' '.join(str(exc).split())}): check that no other "
                "program uses it and that your user may open it (the 'dialout' group on Linux)"
            ) from None
        if not opened or not port.setBaudRate(self.config.baudrate):
            raise HardwareError(f"{self._where()}: cannot set baud rate {self.config.baudrate} on {port_name}")
        self._port = port
        self._packet = sdk.PacketHandler(2.0)
        try:
            if check_models:
                for dxl_id in self.ids:
                    self._check_model(dxl_id)
        except BaseException:
            self.close()
            raise

    def _check_model(self, dxl_id: int) -> None:
        number = self.ping(dxl_id)
        if number != self.config.model_number:
            raise HardwareError(
                f"{self._where()}: servo ID {dxl_id} is a {model_name(number)} (model number {number}), expected "
                f"{model_name(self.config.model_number)} (model number {self.config.model_number}): check "
                f"{self.config.name}.ids and {self.config.name}.model_number"
            )

    def close(self) -> None:
        with self._lock:
            if self._port is not None:
                try:
                    self._port.closePort()
                except Exception:
                    pass
            self._port = None
            self._readers.clear()
            self._writers.clear()

    def _require(self) -> None:
        if self._port is None:
            raise HardwareError(f"{self._where()}: not connected (call connect() first)")

    def _result_text(self, result: int) -> str:
        return self._packet.getTxRxResult(result).replace("[TxRxResult] ", "").rstrip("!")

    def _no_answer(self, dxl_id: int, what: str, result: int) -> HardwareError:
        sdk = _sdk()
        if result == sdk.COMM_RX_CORRUPT:
            return HardwareError(
                f"{self._where()}: corrupted status packet from servo ID {dxl_id} during {what} (bad CRC or "
                f"truncated): check the cable and connectors of ID {dxl_id} and that no other program uses "
                f"{self.config.port}"
            )
        return HardwareError(
            f"{self._where()}: servo ID {dxl_id} does not answer {what} ({self._result_text(result)}): check its "
            f"power (12 V), the daisy-chain cable, that its ID is {dxl_id} and its baud rate is {self.config.baudrate}"
        )

    # --------------------------------------------------------- single servos
    def _retry(self, transaction, result_index: int = 1):
        """Run a request/status transaction, again up to ``retries`` times while it fails
        for want of a valid status packet (register writes are idempotent)."""
        sdk = _sdk()
        with self._lock:
            self._require()
            for _ in range(self.config.retries + 1):
                answer = transaction()
                if answer[result_index] not in (sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_CORRUPT):
                    break
                self.stats.retries += 1
        return answer

    def ping(self, dxl_id: int) -> int:
        """Model number reported by ``dxl_id``."""
        sdk = _sdk()
        number, result, error = self._retry(lambda: self._packet.ping(self._port, dxl_id))
        if result != sdk.COMM_SUCCESS:
            raise self._no_answer(dxl_id, "ping", result)
        return int(number)

    def read(self, name: str, dxl_id: int) -> int:
        sdk = _sdk()
        reg = self.table[name]
        data, result, error = self._retry(lambda: self._packet.readTxRx(self._port, dxl_id, reg.address, reg.size))
        if result != sdk.COMM_SUCCESS:
            raise self._no_answer(dxl_id, f"a read of {name}", result)
        self._check_error(dxl_id, f"reading {name}", error)
        value = int.from_bytes(bytes(data[: reg.size]), "little")
        return _signed(value, reg)

    def write(self, name: str, dxl_id: int, value: int) -> None:
        sdk = _sdk()
        reg = self.table[name]
        payload = _to_bytes(value, reg.size)
        result, error = self._retry(
            lambda: self._packet.writeTxRx(self._port, dxl_id, reg.address, reg.size, payload), result_index=0
        )
        if result != sdk.COMM_SUCCESS:
            raise self._no_answer(dxl_id, f"a write of {name}", result)
        self._check_error(dxl_id, f"writing {name}={value}", error)

    def _check_error(self, dxl_id: int, what: str, error: int) -> None:
        if not error:
            return
        if error & 0x80:
            try:
                status = self.read("hardware_error_status", dxl_id) if "hardware_error_status" in self.table else 0
            except HardwareError:
                status = 0
            raise HardwareError(
                f"{self._where()}: servo ID {dxl_id} reports a hardware error ({describe_hardware_error(status)}) "
                f"while {what}: power-cycle the arm, and check the load and the supply voltage"
            )
        text = self._packet.getRxPacketError(error).replace("[RxPacketError] ", "").rstrip("!")
        raise HardwareError(f"{self._where()}: servo ID {dxl_id} rejected {what}: {text}")

    # ---------------------------------------------------------- whole bus
    def read_all(self, name: str) -> np.ndarray:
        """``read`` of every servo (set-up only; per step use :meth:`sync_read`)."""
        return np.array([self.read(name, i) for i in self.ids], dtype=np.int64)

    def write_all(self, name: str, values: Iterable[int]) -> None:
        """``write`` to every servo with a status reply (set-up only)."""
        for dxl_id, value in zip(self.ids, values, strict=True):
            self.write(name, dxl_id, int(value))

    def sync_read(self, name: str) -> np.ndarray:
        """One Sync Read instruction for ``name`` of all servos; int64 [n] in ``ids`` order."""
        sdk = _sdk()
        reg = self.table[name]
        with self._lock:
            self._require()
            group = self._readers.get(name)
            if group is None:
                group = sdk.GroupSyncRead(self._port, self._packet, reg.address, reg.size)
                for dxl_id in self.ids:
                    group.addParam(dxl_id)
                self._readers[name] = group
            for attempt in range(self.config.retries + 1):
                for dxl_id in self.ids:
                    group.data_dict[dxl_id] = []
                result = group.txRxPacket()
                self.stats.sync_reads += 1
                if result == sdk.COMM_SUCCESS:
                    break
                self.stats.retries += 1
            else:
                failed = next((i for i in self.ids if len(group.data_dict[i]) != reg.size), self.ids[0])
                raise self._no_answer(failed, f"the sync read of {name}", result)
            values = [_signed(group.getData(i, reg.address, reg.size), reg) for i in self.ids]
        return np.array(values, dtype=np.int64)

    def sync_write(self, name: str, values: Sequence[int]) -> None:
        """One Sync Write instruction setting ``name`` on all servos (no status reply)."""
        sdk = _sdk()
        reg = self.table[name]
        values = [int(v) for v in values]
        if len(values) != len(self.ids):
            raise ValueError(f"sync_write {name}: {len(values)} values for {len(self.ids)} servos")
        with self._lock:
            self._require()
            group = self._writers.get(name)
            if group is None:
                group = sdk.GroupSyncWrite(self._port, self._packet, reg.address, reg.size)
                for dxl_id, value in zip(self.ids, values):
                    group.addParam(dxl_id, _to_bytes(value, reg.size))
                self._writers[name] = group
            else:
                for dxl_id, value in zip(self.ids, values):
                    group.changeParam(dxl_id, _to_bytes(value, reg.size))
            result = group.txPacket()
            self.stats.sync_writes += 1
        if result != sdk.COMM_SUCCESS:
            raise HardwareError(
                f"{self._where()}: sync write of {name} failed ({self._result_text(result)}): check the USB adapter"
            )

    def torque_off(self) -> None:
        """Disable torque on every servo; never raises (used on exit, errors and Ctrl-C).

        A Ctrl-C can interrupt a transaction half way and leave the SDK's port marked
        busy, so the flag is reset and stale input dropped before the broadcast write.
        """
        with self._lock:
            if self._port is None:
                return
            try:
                self._port.is_using = False
                self._port.clearPort()
            except Exception:
                pass
            self._writers.pop("torque_enable", None)
            try:
                self.sync_write("torque_enable", [int(TorqueEnable.OFF)] * len(self.ids))
                self._port.ser.flush()  # wait until the bytes are on the wire before a close
            except Exception:
                pass
