"""Frozen dataclasses built fast, for the objects a robot loop's tick makes.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` by name, about 0.25 µs a field:
4 µs for a :class:`~dipmpc.mapping.PlanarState`, several per tick. :func:`builder` makes the same instance from its
fields' values in order, through the slots' descriptors or the instance's dictionary, in a third of that time or
less. It runs no ``__post_init__`` and fills no defaults: it is for classes without a ``__post_init__``, given every
field.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence


def builder(cls: type) -> Callable[[Sequence], object]:
    """A function making an instance of the frozen dataclass ``cls`` from all its fields' values, in order."""
    if "__post_init__" in vars(cls):
        raise TypeError(f"{cls.__name__} has a __post_init__, which builder() would skip")
    names = tuple(field.name for field in dataclasses.fields(cls))
    new = object.__new__
    if "__slots__" in vars(cls):
        setters = tuple(vars(cls)[name].__set__ for name in names)

        def build_slotted(values: Sequence):
            instance = new(cls)
            for set_field, value in zip(setters, values):
                set_field(instance, value)
            return instance

        return build_slotted

    def build(values: Sequence):
        instance = new(cls)
        instance.__dict__.update(zip(names, values))
        return instance

    return build
