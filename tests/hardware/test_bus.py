"""The driver against real Protocol 2.0 bytes: dynamixel_sdk -> pyserial -> pty -> emulator."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import EMULATED_LATENCY_MS, FOLLOWER_IDS, wait_until
from movgrasp.errors import ConfigError, HardwareError
from movgrasp.robot.dynamixel.bus import BusConfig, DynamixelBus
from movgrasp.robot.dynamixel.tables import XM430_W350
from xm430_emulator import INST_PING, INST_SYNC_READ, INST_SYNC_WRITE, crc16, status_packet


def test_crc_matches_the_sdk():
    from dynamixel_sdk import Protocol2PacketHandler

    packet = status_packet(1, 0, bytes([0x10, 0x27, 0xFF, 0xFF, 0xFD, 0x01]))
    assert crc16(packet[:-2]) == Protocol2PacketHandler().updateCRC(0, list(packet), len(packet) - 2)


def test_connect_pings_every_servo_and_reads_signed_values(emulated_bus):
    emu = emulated_bus(FOLLOWER_IDS, positions=[0, 1024, 2048, 3072, 4095])
    bus = DynamixelBus(BusConfig(port=emu.path, ids=FOLLOWER_IDS))
    bus.connect()
    assert emu.count(INST_PING) == 5
    assert bus.sync_read("present_position").tolist() == [0, 1024, 2048, 3072, 4095]
    bus.write("homing_offset", 11, -5)  # signed 4-byte register
    assert bus.read("homing_offset", 11) == -5
    with pytest.raises(HardwareError, match=r"servo ID 11 rejected writing goal_position=-5: .*exceeds the limit"):
        bus.write("goal_position", 11, -5)
    assert bus.read("operating_mode", 12) == 3
    bus.close()


def test_one_sync_read_and_one_sync_write_per_step(emulated_bus):
    emu = emulated_bus()
    bus = DynamixelBus(BusConfig(port=emu.path))
    bus.connect()
    for step in range(5):
        bus.sync_read("present_position")
        bus.sync_write("goal_position", [2000 + step] * 5)
    assert wait_until(lambda: emu.count(INST_SYNC_WRITE) == 5)
    assert emu.count(INST_SYNC_READ) == 5
    assert [v for _, i, v in emu.writes("goal_position") if i == 15][-1] == 2004
    # The packets carry the e-Manual addresses: 132 (present position), 116 (goal position).
    read = next(ins for ins in emu.log if ins.instruction == INST_SYNC_READ)
    assert int.from_bytes(read.params[:2], "little") == XM430_W350["present_position"].address == 132
    assert list(read.params[4:]) == list(FOLLOWER_IDS)
    bus.close()


def test_missing_port_names_the_port():
    bus = DynamixelBus(BusConfig(port="/dev/ttyUSB_missing"))
    with pytest.raises(HardwareError, match=r"/dev/ttyUSB_missing does not exist: check that the USB adapter"):
        bus.connect()


def test_wrong_model_number_is_named(emulated_bus):
    emu = emulated_bus(model_number=[1020, 1020, 1200, 1020, 1020])
    with pytest.raises(HardwareError) as err:
        DynamixelBus(BusConfig(port=emu.path)).connect()
    message = str(err.value)
    assert "servo ID 13 is a XL330-M288 (model number 1200), expected XM430-W350 (model number 1020)" in message
    assert "\n" not in message


def test_servo_that_does_not_answer_is_named(emulated_bus):
    emu = emulated_bus()
    emu.silent_ids = {14}
    with pytest.raises(HardwareError, match=r"servo ID 14 does not answer ping .*check its power"):
        DynamixelBus(BusConfig(port=emu.path)).connect()


def test_corrupted_and_missing_status_packets(emulated_bus):
    emu = emulated_bus()
    bus = DynamixelBus(BusConfig(port=emu.path, retries=1))
    bus.connect()
    emu.corrupt_ids = {13}
    before = bus.stats.retries
    with pytest.raises(HardwareError, match=r"corrupted status packet from servo ID 13 during the sync read"):
        bus.sync_read("present_position")
    assert bus.stats.retries - before == 2    # the first attempt and its one retry
    emu.corrupt_ids = set()
    emu.silent_ids = {15}
    with pytest.raises(HardwareError, match=r"servo ID 15 does not answer the sync read of present_position"):
        bus.sync_read("present_position")
    emu.silent_ids = set()
    assert bus.sync_read("present_position").shape == (5,)  # the bus recovers
    bus.close()


def test_rejected_write_names_the_register(emulated_bus):
    emu = emulated_bus()
    bus = DynamixelBus(BusConfig(port=emu.path))
    bus.connect()
    bus.write("torque_enable", 11, 1)
    with pytest.raises(HardwareError, match=r"servo ID 11 rejected writing operating_mode=5"):
        bus.write("operating_mode", 11, 5)  # EEPROM with torque on
    bus.torque_off()
    assert wait_until(lambda: emu.get(11, "torque_enable") == 0)
    bus.close()


def test_only_emulated_buses_get_a_wider_packet_timeout(emulated_bus):
    emu = emulated_bus()
    bus = DynamixelBus(BusConfig(port=emu.path))
    bus.connect()
    bus.sync_read("present_position")          # 5 status packets of 15 bytes at 1 Mbps
    assert bus._port.packet_timeout == pytest.approx(75 * 0.01 + 2 * EMULATED_LATENCY_MS + 2.0)
    bus.close()
    doc = (Path(__file__).resolve().parents[2] / "docs" / "reliability.md").read_text()
    assert f"latency allowance to {EMULATED_LATENCY_MS:g} ms" in doc


def test_real_buses_keep_the_sdks_packet_timeout():
    from dynamixel_sdk import PortHandler

    port = PortHandler("/dev/ttyUSB0")          # never opened
    port.tx_time_per_byte = 1000.0 / 1_000_000 * 10.0
    port.setPacketTimeout(11)                   # a ping's status packet
    assert port.packet_timeout == pytest.approx(11 * 0.01 + 2 * 16 + 2.0)   # ms: 2 x USB latency + 2


@pytest.mark.parametrize("kwargs, key", [({"baudrate": 1234}, "baudrate"), ({"ids": (1, 1, 2)}, "duplicates"),
                                         ({"ids": ()}, "empty")])
def test_bus_config_is_validated(kwargs, key):
    with pytest.raises(ConfigError, match=key):
        BusConfig(**kwargs)
