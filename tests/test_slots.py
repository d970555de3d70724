"""``quick_init``: the same objects as the dataclass's own ``__init__`` (fields, defaults,
default factories, equality, hashing, repr, pickling, immutability), for the classes the tick
builds, and a refusal for classes whose ``__init__`` does more than store."""

import dataclasses
import math
import pickle

import numpy as np
import pytest

from ua_sumo.sensors.gps import GpsFix
from ua_sumo.sensors.suite import SensorReading
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, PlantOutput, WorldSnapshot
from ua_sumo.sim.loop import EgoStep
from ua_sumo.slots import quick_init


@dataclasses.dataclass(frozen=True, slots=True)
class _Plain:
    a: float
    b: str = "x"
    c: list = dataclasses.field(default_factory=lambda: [1.0])


@quick_init
@dataclasses.dataclass(frozen=True, slots=True)
class _Quick:
    a: float
    b: str = "x"
    c: list = dataclasses.field(default_factory=lambda: [1.0])


def test_same_objects_as_the_generated_init():
    for args, kwargs in (((1.5,), {}), ((1.5, "y"), {}), ((), {"a": 2.0, "c": [3.0]})):
        quick, plain = _Quick(*args, **kwargs), _Plain(*args, **kwargs)
        assert (quick.a, quick.b, quick.c) == (plain.a, plain.b, plain.c)
    q1, q2 = _Quick(1.0), _Quick(1.0)
    assert q1.c is not q2.c  # a fresh default per object
    assert q1 == q2 and repr(q1) == "_Quick(a=1.0, b='x', c=[1.0])"
    assert dataclasses.replace(q1, b="z") == _Quick(1.0, "z")
    with pytest.raises(dataclasses.FrozenInstanceError):
        q1.a = 2.0
    with pytest.raises(TypeError):  # a missing field is refused as before
        _Quick()
    p = PlantInput(0.1, 0.2, 0.3, 0.04, brake_effectiveness=0.5)
    assert hash(p) == hash(PlantInput(0.1, 0.2, 0.3, 0.04, 0.0, 0.0, 0.5))
    assert pickle.loads(pickle.dumps(p)) == p and p.throttle_limit == 1.0


@pytest.mark.parametrize(
    "cls",
    [
        PlantOutput,
        PlantInput,
        SensorReading,
        GpsFix,
        EgoStep,
        EgoPose,
        Neighbour,
        WorldSnapshot,
    ],  # fmt: skip
)
def test_the_ticks_classes_store_each_field_in_its_place(cls):
    # Every field given (a distinct object each, so that a swap of two shows), the object
    # holds exactly those; the class's __init__ is the quick one.
    assert cls.__init__.__code__.co_filename == "<string>"
    values = [
        np.full(2, float(i)) if i % 2 else 0.5 + i for i in range(len(dataclasses.fields(cls)))
    ]
    obj = cls(*values)
    for f, v in zip(dataclasses.fields(cls), values, strict=True):
        assert getattr(obj, f.name) is v, f.name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, dataclasses.fields(cls)[0].name, 1.0)


def test_refuses_what_it_cannot_serve():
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

    @dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
    class KeywordsOnly:  # its signature would silently become positional
        x: float

    for cls in (Checked, Mutable, NoSlots, Derived, KeywordsOnly, float):
        with pytest.raises(TypeError):
            quick_init(cls)
