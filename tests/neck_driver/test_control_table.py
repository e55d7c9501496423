"""Control tables: the SDK's data files and the built-in layout agree; attributes are sane."""

from __future__ import annotations

import pytest

from neck_driver import control_table as ct
from neck_driver.control_table import Reg

pytestmark = pytest.mark.ideal_only("builds no servo")


@pytest.mark.parametrize("number", sorted(ct.MODELS))
def test_layout_from_sdk_files_matches_builtin(number):
    table = ct.control_table(number)
    assert table.source == "sdk"
    builtin = ct.builtin_layout()
    for reg in table:
        assert (reg.address, reg.size) == builtin[reg.reg], reg.name


def test_known_addresses_and_defaults():
    xl = ct.control_table(1060)
    assert xl[Reg.GOAL_POSITION].address == 116 and xl[Reg.GOAL_POSITION].size == 4
    assert xl[Reg.PRESENT_POSITION].signed
    assert xl[Reg.VELOCITY_LIMIT].default == 265
    assert xl[Reg.SHUTDOWN].default == 0x34
    assert xl[Reg.RETURN_DELAY_TIME].default == 250
    assert Reg.PRESENT_LOAD in xl and Reg.PRESENT_CURRENT not in xl
    xm = ct.control_table(1020)
    assert xm[Reg.VELOCITY_LIMIT].default == 200
    assert Reg.PRESENT_CURRENT in xm and Reg.CURRENT_LIMIT in xm


def test_eeprom_flag_matches_address_split():
    for number in ct.MODELS:
        for reg in ct.control_table(number):
            assert reg.eeprom == (reg.address < ct.EEPROM_END), reg.name


def test_read_only_registers():
    xl = ct.control_table(1060)
    for reg in (Reg.MODEL_NUMBER, Reg.PRESENT_POSITION, Reg.HARDWARE_ERROR_STATUS, Reg.MOVING):
        assert not xl[reg].writable
    assert xl[Reg.TORQUE_ENABLE].writable


def test_unknown_model():
    with pytest.raises(ValueError):
        ct.control_table(9999)
    with pytest.raises(ValueError):
        ct.model_by_name("ax-12")
    assert ct.model_by_name("XL430-W250").number == 1060


def test_covering():
    xl = ct.control_table(1060)
    regs = [r.reg for r in xl.covering(108, 12)]
    assert regs == [Reg.PROFILE_ACCELERATION, Reg.PROFILE_VELOCITY, Reg.GOAL_POSITION]
