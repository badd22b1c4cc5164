"""``policy_runtime.perception`` loads its submodules on first use and serves the same objects."""

from __future__ import annotations

import importlib

import pytest

import policy_runtime.perception as perception


@pytest.mark.parametrize("name", perception.__all__)
def test_each_public_name_is_its_submodules_object(name: str) -> None:
    defining = importlib.import_module(f"policy_runtime.perception.{perception._SUBMODULE[name]}")
    assert getattr(perception, name) is getattr(defining, name)
    assert name in dir(perception)


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'voxelise'"):
        _ = perception.voxelise  # the wrong spelling, on purpose
