"""The firmware in simavr, shared by the firmware-in-the-loop tests: built once per run, one fresh MCU per test."""

import pytest

from softfd_arduino_bridge.firmware_sim import FirmwareSim, build


@pytest.fixture(scope='session')
def firmware(tmp_path_factory):
    return build(tmp_path_factory.mktemp('firmware'))


@pytest.fixture
def device(firmware):
    sim = FirmwareSim(firmware)
    yield sim
    sim.close()
