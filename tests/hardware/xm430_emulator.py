"""A byte-level emulator of a chain of XM430-W350 servos on a pseudo-terminal.

The real ``dynamixel_sdk`` (through pyserial) opens :attr:`EmulatedXM430Bus.path`, the
slave side of an ``os.openpty()`` pair, exactly as it would open ``/dev/ttyUSB0``.
A thread reads the master side, parses Protocol 2.0 instruction packets (header
``FF FF FD 00``, byte stuffing, CRC-16/IBM poly 0x8005 as in the e-Manual "Protocol
2.0", section 3 "CRC"), and answers ping, read, write, sync read and sync write with
status packets from a per-ID control table laid out as in
``movgrasp.robot.dynamixel.tables.XM430_W350``.

Servo behaviour modelled: EEPROM registers refuse writes while torque is on (access
error); read-only registers refuse writes; a goal position outside the Min/Max
Position Limit is refused (data limit error) as the e-Manual describes; with torque
on, the present position jumps to the goal (the time-based profile is not
simulated); with torque off the present position is whatever the test sets
(a leader arm moved by hand). Faults for tests: ``corrupt_ids`` (status packets
with a wrong CRC) and ``silent_ids`` (no status packet at all).
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from dataclasses import dataclass

from movgrasp.robot.dynamixel.tables import CONTROL_TABLE_SIZE, XM430_W350, XM430_W350_MODEL_NUMBER

INST_PING, INST_READ, INST_WRITE = 0x01, 0x02, 0x03
INST_STATUS, INST_SYNC_READ, INST_SYNC_WRITE = 0x55, 0x82, 0x83
BROADCAST = 0xFE
ERR_INSTRUCTION, ERR_CRC, ERR_DATA_LIMIT, ERR_ACCESS = 0x02, 0x03, 0x06, 0x07

_READ_ONLY = {"model_number", "model_information", "firmware_version", "registered_instruction",
              "hardware_error_status", "realtime_tick", "moving", "moving_status", "present_pwm",
              "present_current", "present_velocity", "present_position", "velocity_trajectory",
              "position_trajectory", "present_input_voltage", "present_temperature"}


def crc16(data: bytes) -> int:
    """CRC-16 of the e-Manual (polynomial x^16 + x^15 + x^2 + 1, 0x8005, no reflection)."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing: insert 0xFD after every FF FF FD inside instruction..params."""
    out = bytearray()
    for b in body:
        out.append(b)
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd" and i + 1 < len(body) and body[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


def status_packet(dxl_id: int, error: int, params: bytes, corrupt: bool = False) -> bytes:
    body = stuff(bytes([INST_STATUS, error]) + params)
    length = len(body) + 2
    packet = bytes([0xFF, 0xFF, 0xFD, 0x00, dxl_id, length & 0xFF, length >> 8]) + body
    crc = crc16(packet) ^ (0x5A5A if corrupt else 0)
    return packet + bytes([crc & 0xFF, crc >> 8])


@dataclass
class Instruction:
    """One instruction packet the emulator received (for assertions in tests)."""

    time: float
    id: int
    instruction: int
    params: bytes


class EmulatedXM430Bus:
    """A chain of emulated XM430-W350 servos answering on a pseudo-terminal."""

    def __init__(self, ids, model_number: int = XM430_W350_MODEL_NUMBER, positions=None) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # pyserial sets raw mode too; this covers the moment before it opens
        self.path = os.ttyname(self.slave)
        self.tables: dict[int, bytearray] = {}
        for k, dxl_id in enumerate(ids):
            table = bytearray(CONTROL_TABLE_SIZE)
            self.tables[dxl_id] = table
            number = model_number[k] if isinstance(model_number, (list, tuple)) else model_number
            self._put(dxl_id, "model_number", number)
            self._put(dxl_id, "firmware_version", 48)
            self._put(dxl_id, "id", dxl_id)
            self._put(dxl_id, "baud_rate", 3)
            self._put(dxl_id, "operating_mode", 3)
            self._put(dxl_id, "max_position_limit", 4095)
            self._put(dxl_id, "min_position_limit", 0)
            self._put(dxl_id, "present_position", 2048 if positions is None else int(positions[k]))
            self._put(dxl_id, "goal_position", self.get(dxl_id, "present_position"))
        self.corrupt_ids: set[int] = set()
        self.silent_ids: set[int] = set()
        self.log: list[Instruction] = []
        self._lock = threading.Lock()
        self._buffer = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="xm430-emulator", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ control table
    def _put(self, dxl_id: int, name: str, value: int) -> None:
        reg = XM430_W350[name]
        value = int(value) & ((1 << (8 * reg.size)) - 1)
        self.tables[dxl_id][reg.address : reg.address + reg.size] = value.to_bytes(reg.size, "little")

    def get(self, dxl_id: int, name: str) -> int:
        reg = XM430_W350[name]
        raw = int.from_bytes(self.tables[dxl_id][reg.address : reg.address + reg.size], "little")
        if reg.signed and raw >= 1 << (8 * reg.size - 1):
            raw -= 1 << (8 * reg.size)
        return raw

    def set_present(self, dxl_id: int, ticks: int) -> None:
        """Move a servo by hand (leader arm, torque off)."""
        with self._lock:
            self._put(dxl_id, "present_position", ticks)

    # ------------------------------------------------------------ log helpers
    def writes(self, name: str) -> list[tuple[float, int, int]]:
        """(time, id, value) of every write or sync write that covered register ``name``."""
        reg = XM430_W350[name]
        out = []
        with self._lock:
            log = list(self.log)
        for ins in log:
            if ins.instruction == INST_WRITE:
                addr = int.from_bytes(ins.params[:2], "little")
                data = ins.params[2:]
                if addr <= reg.address and reg.address + reg.size <= addr + len(data):
                    off = reg.address - addr
                    out.append((ins.time, ins.id, int.from_bytes(data[off : off + reg.size], "little")))
            elif ins.instruction == INST_SYNC_WRITE:
                addr = int.from_bytes(ins.params[:2], "little")
                size = int.from_bytes(ins.params[2:4], "little")
                if addr <= reg.address and reg.address + reg.size <= addr + size:
                    off = reg.address - addr
                    rest = ins.params[4:]
                    for k in range(0, len(rest), size + 1):
                        chunk = rest[k + 1 + off : k + 1 + off + reg.size]
                        out.append((ins.time, rest[k], int.from_bytes(chunk, "little")))
        return out

    def count(self, instruction: int) -> int:
        with self._lock:
            return sum(1 for ins in self.log if ins.instruction == instruction)

    def write_packets(self) -> int:
        return self.count(INST_WRITE) + self.count(INST_SYNC_WRITE)

    # ------------------------------------------------------------ serving
    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.master], [], [], 0.02)
                if not ready:
                    continue
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            self._buffer.extend(chunk)
            self._parse()

    def _parse(self) -> None:
        buf = self._buffer
        while True:
            start = buf.find(b"\xff\xff\xfd\x00")
            if start < 0:
                del buf[: max(0, len(buf) - 3)]
                return
            del buf[:start]
            if len(buf) < 7:
                return
            length = buf[5] | (buf[6] << 8)
            total = 7 + length
            if len(buf) < total:
                return
            packet = bytes(buf[:total])
            del buf[:total]
            dxl_id = packet[4]
            crc = packet[-2] | (packet[-1] << 8)
            if crc16(packet[:-2]) != crc:
                if dxl_id in self.tables:
                    self._send(dxl_id, ERR_CRC, b"")
                continue
            body = unstuff(packet[7:-2])
            instruction, params = body[0], body[1:]
            with self._lock:
                self.log.append(Instruction(time.monotonic(), dxl_id, instruction, params))
            self._dispatch(dxl_id, instruction, params)

    def _send(self, dxl_id: int, error: int, params: bytes) -> None:
        if dxl_id in self.silent_ids:
            return
        os.write(self.master, status_packet(dxl_id, error, params, corrupt=dxl_id in self.corrupt_ids))

    def _dispatch(self, dxl_id: int, instruction: int, params: bytes) -> None:
        targets = list(self.tables) if dxl_id == BROADCAST else ([dxl_id] if dxl_id in self.tables else [])
        if instruction == INST_PING:
            for i in targets:
                self._send(i, 0, bytes(self.tables[i][0:2]) + bytes([self.tables[i][6]]))
        elif instruction == INST_READ:
            addr = int.from_bytes(params[:2], "little")
            size = int.from_bytes(params[2:4], "little")
            for i in targets:
                with self._lock:
                    data = bytes(self.tables[i][addr : addr + size])
                self._send(i, 0, data)
        elif instruction == INST_WRITE:
            addr = int.from_bytes(params[:2], "little")
            for i in targets:
                error = self._apply(i, addr, params[2:])
                if dxl_id != BROADCAST:
                    self._send(i, error, b"")
        elif instruction == INST_SYNC_READ:
            addr = int.from_bytes(params[:2], "little")
            size = int.from_bytes(params[2:4], "little")
            for i in params[4:]:
                if i in self.tables:
                    with self._lock:
                        data = bytes(self.tables[i][addr : addr + size])
                    self._send(i, 0, data)
        elif instruction == INST_SYNC_WRITE:
            addr = int.from_bytes(params[:2], "little")
            size = int.from_bytes(params[2:4], "little")
            rest = params[4:]
            for k in range(0, len(rest), size + 1):
                i = rest[k]
                if i in self.tables:
                    self._apply(i, addr, rest[k + 1 : k + 1 + size])
        else:
            for i in targets:
                if dxl_id != BROADCAST:
                    self._send(i, ERR_INSTRUCTION, b"")

    def _apply(self, dxl_id: int, addr: int, data: bytes) -> int:
        """Write ``data`` at ``addr`` of one servo as the firmware would; return the error code."""
        with self._lock:
            torque_on = self.get(dxl_id, "torque_enable") == 1
            for name, reg in XM430_W350.items():
                if addr <= reg.address < addr + len(data):
                    if name in _READ_ONLY or (reg.eeprom and torque_on):
                        return ERR_ACCESS
            if addr <= XM430_W350["goal_position"].address < addr + len(data):
                reg = XM430_W350["goal_position"]
                off = reg.address - addr
                goal = int.from_bytes(data[off : off + reg.size], "little", signed=True)
                if not self.get(dxl_id, "min_position_limit") <= goal <= self.get(dxl_id, "max_position_limit"):
                    return ERR_DATA_LIMIT
            self.tables[dxl_id][addr : addr + len(data)] = data
            if self.get(dxl_id, "torque_enable") == 1:
                self._put(dxl_id, "present_position", self.get(dxl_id, "goal_position"))
            return 0
