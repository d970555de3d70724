"""The loop's messages keep their dataclass contract with the cheaper ``__init__``."""

import dataclasses
import inspect

import numpy as np
import pytest

from ua_sumo import signals
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, PlantOutput, WorldSnapshot

QUICK = [
    signals.Neighbour,
    signals.EgoPose,
    signals.WorldSnapshot,
    signals.DriverCommand,
    signals.PlantInput,
    signals.PlantOutput,
]


def _plain(cls):
    """The same fields as a plain frozen slotted dataclass (the generated ``__init__``)."""
    spec = [
        (f.name, f.type, dataclasses.field(default=f.default, default_factory=f.default_factory))
        for f in dataclasses.fields(cls)
    ]
    return dataclasses.make_dataclass(f"Plain{cls.__name__}", spec, frozen=True, slots=True)


def _values(cls, salt: float):
    out = {}
    for i, f in enumerate(dataclasses.fields(cls)):
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
            continue
        out[f.name] = f"id{i}" if f.type in ("str", str) else salt + i
    return out


def _assert_same_fields(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y and type(x) is type(y), f.name


@pytest.mark.parametrize("cls", QUICK, ids=lambda c: c.__name__)
def test_quick_init_builds_what_the_generated_init_builds(cls):
    plain = _plain(cls)
    kw = _values(cls, 0.5)
    _assert_same_fields(cls(**kw), plain(**kw))
    _assert_same_fields(cls(*kw.values()), cls(**kw))  # positional, in field order
    sig, ref = inspect.signature(cls), inspect.signature(plain)
    assert list(sig.parameters) == list(ref.parameters)
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:  # plain defaults show in the signature
            assert sig.parameters[f.name].default == ref.parameters[f.name].default, f.name
        elif f.default_factory is dataclasses.MISSING:  # required
            assert sig.parameters[f.name].default is inspect.Parameter.empty, f.name


@pytest.mark.parametrize("cls", QUICK, ids=lambda c: c.__name__)
def test_messages_stay_frozen_dataclasses(cls):
    obj = cls(**_values(cls, 1.5))
    name = dataclasses.fields(cls)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, name, 0.0)
    # Slots: no other attribute either (Python 3.11's frozen slotted __setattr__ says so
    # with a TypeError from its super() call, the plain dataclass alike).
    with pytest.raises((AttributeError, TypeError)):
        obj.not_a_field = 1.0
    again = dataclasses.replace(obj, **{name: getattr(obj, name)})
    assert again is not obj
    _assert_same_fields(again, obj)
    with pytest.raises(TypeError):
        cls()
    with pytest.raises(TypeError):
        cls(**_values(cls, 1.5), not_a_field=1.0)


def test_default_factories_give_each_message_its_own_arrays():
    a = PlantOutput(*range(13))
    b = PlantOutput(*range(13))
    assert a.wheel_torque_nm is not b.wheel_torque_nm
    np.testing.assert_array_equal(a.tyre_fz_n, np.zeros(4))
    assert a.brake_torque_nm == 0.0
    given = np.ones(4)
    assert PlantOutput(*range(13), wheel_torque_nm=given).wheel_torque_nm is given
    assert PlantInput(0.1, 0.0, 0.0, 0.02).throttle_limit == 1.0


def test_snapshot_replace_keeps_the_other_fields():
    pose = EgoPose(10.0, -1.8, 0.0, 20.0)
    lead = Neighbour("a", 30.0, 18.0, 0.0, 0, 4.7)
    snap = WorldSnapshot(1.0, "ego", pose, 0.1, 0, 0.02, 0.001, 30.0, 3.6, lead, None, 1,
                         None, None, 20.0, 0)  # fmt: skip
    moved = dataclasses.replace(snap, leader=None, time_s=1.02)
    assert moved.leader is None and moved.time_s == 1.02
    assert moved.pose is pose and moved.sumo_speed_mps == 20.0 and moved.adjacent_lane_index == 1
