"""A cheaper ``__init__`` for the frozen, slotted dataclasses built at every 50 Hz tick.

The generated ``__init__`` of a frozen dataclass stores each field with ``object.__setattr__``
(the class forbids plain assignment), which costs about as much as a small function call per
field: a 16-field ``WorldSnapshot`` cost 10-16 us to build here, a 17-field ``SensorReading``
about 5 us. :func:`quick_init` gives the class an ``__init__`` with the same signature, defaults
and default factories that stores each field through its slot's own descriptor, a third to a
half of that cost. The class stays a frozen dataclass: assignment raises
``FrozenInstanceError``; ``dataclasses.replace``, equality, hashing, ``repr`` and pickling are
unchanged.

It serves only classes whose ``__init__`` does nothing but store the fields: frozen and slotted
dataclasses without ``__post_init__`` and without ``InitVar``, ``init=False`` or keyword-only
fields.
"""

from __future__ import annotations

from dataclasses import MISSING, fields
from typing import Any, TypeVar

T = TypeVar("T")


def quick_init(cls: type[T]) -> type[T]:
    """Give ``cls`` the cheaper ``__init__`` (module docstring); a class decorator placed
    above ``@dataclass(frozen=True, slots=True)``. Raises TypeError for a class it cannot
    serve."""
    params_of = getattr(cls, "__dataclass_params__", None)
    if params_of is None or not params_of.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__} is not a frozen, slotted dataclass")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__} has __post_init__, which quick_init would skip")
    all_fields = fields(cls)
    if any(not f.init for f in all_fields) or len(all_fields) != len(cls.__slots__):
        raise TypeError(f"{cls.__name__} has fields outside __init__ or slots of its own")
    if any(f.kw_only for f in all_fields):
        raise TypeError(f"{cls.__name__} has keyword-only fields; quick_init makes all positional")
    params, body = [], []
    env: dict[str, Any] = {"_MISSING": MISSING}
    for f in all_fields:
        env[f"_set_{f.name}"] = cls.__dict__[f.name].__set__
        if f.default is not MISSING:
            env[f"_dflt_{f.name}"] = f.default
            params.append(f"{f.name}=_dflt_{f.name}")
        elif f.default_factory is not MISSING:
            env[f"_fact_{f.name}"] = f.default_factory
            params.append(f"{f.name}=_MISSING")
            body.append(f"    if {f.name} is _MISSING:\n        {f.name} = _fact_{f.name}()\n")
        else:
            params.append(f.name)
        body.append(f"    _set_{f.name}(self, {f.name})\n")
    src = f"def __init__(self, {', '.join(params)}):\n{''.join(body)}"
    exec(src, env)  # noqa: S102 (built from the field names only, as dataclasses does)
    init = env["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init
    return cls


__all__ = ["quick_init"]
