"""The gripper passes cmt's hand contract, exactly as a built-in hand does."""

import pytest

from cmt_core.testing import HandContractTests


class TestGripper3(HandContractTests):
    hand_name = "gripper3"
