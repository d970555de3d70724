"""A cheaper constructor for the frozen, slotted dataclasses built at every 50 Hz tick.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` (the class
forbids plain assignment), which looks the attribute up anew for every field: about 0.4 us a
field here, 7-9 us for the 18 fields of ``PlantOutput``, built once per ego and tick.
:func:`slot_builder` gives a function that takes every field positionally and stores each one
through its slot's own descriptor, about a quarter of that cost. The object is an ordinary
instance of the class (equality, hashing, repr, pickling and immutability unchanged).

It serves only classes whose ``__init__`` does nothing but store the fields: frozen and slotted
dataclasses without ``__post_init__`` and without ``InitVar`` or ``init=False`` fields. Every
field must be passed (defaults are not filled in), and no value is checked or converted, just
as the dataclass itself does not.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def slot_builder(cls: type[T]) -> Callable[..., T]:
    """``build(*values)`` equal to ``cls(*values)`` with every field given in order, but cheaper
    (module docstring). Raises TypeError for a class it cannot serve."""
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__} is not a frozen, slotted dataclass")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__} has __post_init__, which the builder would skip")
    fields = dataclasses.fields(cls)
    if any(not f.init for f in fields) or len(fields) != len(cls.__slots__):
        raise TypeError(f"{cls.__name__} has fields outside __init__ or slots of its own")
    names = [f.name for f in fields]
    # The descriptors' setters as locals of a generated function (as dataclasses generates
    # __init__), so that a call costs no lookups at all.
    scope: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    for i, name in enumerate(names):
        scope[f"_set{i}"] = cls.__dict__[name].__set__
    args = ", ".join(f"v{i}" for i in range(len(names)))
    body = "".join(f"    _set{i}(o, v{i})\n" for i in range(len(names)))
    src = f"def build({args}):\n    o = _new(_cls)\n{body}    return o\n"
    exec(src, scope)  # noqa: S102 (source built above from field positions only)
    build = scope["build"]
    build.__qualname__ = build.__name__ = f"build_{cls.__name__}"
    build.__doc__ = f"{cls.__name__}({', '.join(names)}), all positional."
    return build


__all__ = ["slot_builder"]
