"""``slot_builder``: the same object as the frozen dataclass's constructor, for the classes the
tick builds with it, and a refusal for classes whose ``__init__`` does more than store."""

import dataclasses
import math
import pickle

import numpy as np
import pytest

from ua_sumo.sensors.gps import GpsFix
from ua_sumo.sensors.suite import SensorReading
from ua_sumo.signals import PlantInput, PlantOutput
from ua_sumo.sim.loop import EgoStep
from ua_sumo.slots import slot_builder


def _values(cls):
    # A distinct value per field, so that a swap of two fields shows (no field is checked).
    return [0.5 + i if i % 2 else np.full(2, float(i)) for i in range(len(dataclasses.fields(cls)))]


@pytest.mark.parametrize("cls", [PlantOutput, PlantInput, SensorReading, GpsFix, EgoStep])
def test_builder_gives_the_constructors_object(cls):
    values = _values(cls)
    built, made = slot_builder(cls)(*values), cls(*values)
    assert type(built) is cls
    for f, v in zip(dataclasses.fields(cls), values, strict=True):
        assert getattr(built, f.name) is v is getattr(made, f.name), f.name
    assert repr(built) == repr(made)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(built, dataclasses.fields(cls)[0].name, 1.0)
    if cls is PlantInput:  # comparable and hashable like the constructor's object
        floats = [0.5 + i for i in range(len(values))]
        built, made = slot_builder(cls)(*floats), cls(*floats)
        assert built == made and hash(built) == hash(made)
        assert pickle.loads(pickle.dumps(built)) == made
    with pytest.raises(TypeError):  # every field must be given
        slot_builder(cls)(*values[:-1])


def test_builder_refuses_what_it_cannot_build():
    @dataclasses.dataclass(frozen=True, slots=True)
    class Checked:
        x: float

        def __post_init__(self):
            if not math.isfinite(self.x):
                raise ValueError("x")

    @dataclasses.dataclass(slots=True)
    class Mutable:
        x: float

    @dataclasses.dataclass(frozen=True)
    class NoSlots:
        x: float

    @dataclasses.dataclass(frozen=True, slots=True)
    class Derived:
        x: float
        y: float = dataclasses.field(default=0.0, init=False)

    for cls in (Checked, Mutable, NoSlots, Derived, float):
        with pytest.raises(TypeError):
            slot_builder(cls)
