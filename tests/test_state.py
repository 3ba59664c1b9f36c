"""The state dataclasses keep their dataclass behaviour: signature, defaults, repr, equality, hash, immutability."""
import copy
import dataclasses
import inspect
import pickle

import pytest

from quadfo_mav.state import ZERO3, Command, ControlOutput, Reference, VehicleState

SAMPLES = [
    VehicleState(1.0, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (0.1, 0.2, 0.3), (0.4, 0.5, 0.6)),
    Reference(2.0, (1.0, 0.0, -1.0), yaw_rad=0.5),
    Command(3.0, 15.0, (0.1, 0.2, 0.3), (0.0, 0.1, 0.2), saturation=5),
    ControlOutput(Command(3.0, 15.0, ZERO3, ZERO3), (0.0,) * 6, (1.0,) * 6),
]


@pytest.mark.parametrize("obj", SAMPLES, ids=lambda o: type(o).__name__)
def test_dataclass_behaviour(obj):
    cls = type(obj)
    fs = dataclasses.fields(cls)
    values = [getattr(obj, f.name) for f in fs]
    # positional, keyword and default arguments as the generated __init__ takes them
    assert cls(*values) == obj and cls(**{f.name: v for f, v in zip(fs, values)}) == obj
    params = list(inspect.signature(cls).parameters.values())
    assert [(p.name, p.default) for p in params] == [
        (f.name, inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default) for f in fs]
    assert repr(obj) == f"{cls.__name__}(" + ", ".join(f"{f.name}={v!r}" for f, v in zip(fs, values)) + ")"
    assert hash(obj) == hash(cls(*values)) and obj != cls(*values[:-1], "other")
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, fs[0].name, 0.0)
    with pytest.raises(TypeError):
        cls(*values, 1.0)  # one argument too many
    assert dataclasses.replace(obj) == obj and pickle.loads(pickle.dumps(obj)) == obj and copy.deepcopy(obj) == obj
    assert not hasattr(obj, "__dict__")  # still slotted
