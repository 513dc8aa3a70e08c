"""Every registered hand passes the hand contract (the registry is the list)."""

import pytest

from cmt_core import build_registry
from cmt_core.testing import HandContractTests, load_registered_hand

HAND_NAMES = build_registry().hand_names()


class TestRegisteredHand(HandContractTests):
    @pytest.fixture(scope="class", params=[pytest.param(n, id=n) for n in HAND_NAMES])
    @classmethod
    def hand(cls, request):
        return load_registered_hand(request.param)


def test_builtin_hands_are_registered():
    assert {"shadowhand", "inspire", "mano"} <= set(HAND_NAMES)
