"""Frozen dataclasses built from their fields' values: the same objects their constructors make."""

import dataclasses

import numpy as np
import pytest

from dipmpc.controller import Command, ControllerStatus
from dipmpc.mapping import PlanarState
from dipmpc.records import builder


@pytest.mark.parametrize("cls", [PlanarState, Command])
def test_a_built_instance_equals_the_constructed_one_and_stays_frozen(cls):
    fields = dataclasses.fields(cls)
    values = [float(index) for index in range(len(fields))]
    if cls is Command:
        values[3] = ControllerStatus("balancing")
    built, constructed = builder(cls)(values), cls(*values)
    assert type(built) is cls
    assert dataclasses.astuple(built) == dataclasses.astuple(constructed)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(built, fields[0].name, 1.0)


def test_a_class_with_post_init_is_refused():
    @dataclasses.dataclass(frozen=True)
    class Checked:
        x: float

        def __post_init__(self):
            if not np.isfinite(self.x):
                raise ValueError("x must be finite")

    with pytest.raises(TypeError, match="__post_init__"):
        builder(Checked)
