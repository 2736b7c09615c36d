"""gt_plant.quality: the severity bits of OPC UA status codes, the Uncertain policy and the description."""
from __future__ import annotations

from dataclasses import dataclass

import pytest

from gt_plant.errors import PlantError
from gt_plant.quality import Quality, code_of, describe, usable
from gt_unit.errors import GtError

# Well-known codes of OPC UA Part 4/6 (values from the specification's StatusCode table)
GOOD = 0x00000000
GOOD_CLAMPED = 0x00300000
UNCERTAIN = 0x40000000
UNCERTAIN_LAST_USABLE = 0x40900000
UNCERTAIN_SENSOR_NOT_ACCURATE = 0x40930000
BAD = 0x80000000
BAD_COMMUNICATION = 0x80050000
BAD_NOT_CONNECTED = 0x808A0000
RESERVED_11 = 0xC0000000


@dataclass(frozen=True)
class _StatusCode:          # the shape of asyncua's ua.StatusCode
    value: int


@pytest.mark.parametrize("code, quality", [
    (GOOD, Quality.GOOD), (GOOD_CLAMPED, Quality.GOOD), (0x3FFFFFFF, Quality.GOOD),
    (UNCERTAIN, Quality.UNCERTAIN), (UNCERTAIN_LAST_USABLE, Quality.UNCERTAIN),
    (UNCERTAIN_SENSOR_NOT_ACCURATE, Quality.UNCERTAIN), (0x7FFFFFFF, Quality.UNCERTAIN),
    (BAD, Quality.BAD), (BAD_COMMUNICATION, Quality.BAD), (BAD_NOT_CONNECTED, Quality.BAD), (0xBFFFFFFF, Quality.BAD),
    (RESERVED_11, Quality.BAD), (0xFFFFFFFF, Quality.BAD),
])
def test_the_two_top_bits_give_the_class(code, quality):
    assert Quality.of(code) is quality
    assert Quality(code) is quality                     # the enum call classifies an int too
    assert Quality.of(_StatusCode(code)) is quality      # asyncua's StatusCode object


def test_the_enum_values_are_the_class_names_and_none_is_good():
    assert [q.value for q in Quality] == ["Good", "Uncertain", "Bad"]
    assert Quality("Bad") is Quality.BAD
    assert Quality.of(None) is Quality.GOOD and code_of(None) == 0


@pytest.mark.parametrize("code", [GOOD, GOOD_CLAMPED])
def test_good_is_usable_under_both_policies(code):
    assert usable(code, "bad") and usable(code, "good")


@pytest.mark.parametrize("code", [UNCERTAIN, UNCERTAIN_LAST_USABLE, UNCERTAIN_SENSOR_NOT_ACCURATE])
def test_uncertain_follows_the_policy(code):
    assert usable(code, "good") is True
    assert usable(code, "bad") is False


@pytest.mark.parametrize("code", [BAD, BAD_COMMUNICATION, BAD_NOT_CONNECTED, RESERVED_11])
def test_bad_is_never_usable(code):
    assert usable(code, "bad") is False and usable(code, "good") is False


def test_describe_gives_the_class_and_eight_hex_digits():
    assert describe(BAD) == "Bad (0x80000000)"
    assert describe(BAD_NOT_CONNECTED) == "Bad (0x808A0000)"
    assert describe(UNCERTAIN_LAST_USABLE) == "Uncertain (0x40900000)"
    assert describe(GOOD) == "Good (0x00000000)"
    assert describe(_StatusCode(GOOD_CLAMPED)) == "Good (0x00300000)"


@pytest.mark.parametrize("status", [-1, 2 ** 32, 1.5, float("nan"), "Bad", True, [0], _StatusCode(-5)])
def test_a_status_that_is_not_a_uint32_is_a_clear_error(status):
    with pytest.raises(PlantError, match="UInt32"):
        Quality.of(status)
    with pytest.raises(GtError):
        describe(status)
    with pytest.raises(PlantError):
        usable(status, "good")


def test_an_unknown_uncertain_policy_is_refused():
    with pytest.raises(PlantError, match=r"uncertain must be one of \['bad', 'good'\]"):
        usable(GOOD, "maybe")
