"""Plain pickle (and `copy.deepcopy`) of objects that hold generated code.

Envs, systems and tasks keep code generated for their own constants: sympy-lambdified
reference functions, closures around them, handles of the compiled step (`kernels`) and
caches keyed by object identity or memory address. None of it pickles by
reference, and all of it is a function of the object's other attributes. `Rebuildable`
therefore pickles only those other attributes and makes the code again when the object is
loaded:

* an attribute whose value is generated code (a function that is not reachable by its
  module and qualified name, a bound method or `functools.partial` of one, or a
  tuple/list of such) is left out of the pickled state;
* the attributes a class names in `_derived` (caches of identities or addresses, compiled
  handles) are left out too;
* on loading, the instance dict is restored and `_rebuild()` is called, which recomputes
  what the class computes at construction from the same data; `functools.cached_property`
  values are simply recomputed on first use. An attribute left out and neither restored by
  `_rebuild` nor a `cached_property` raises `TypeError` naming it (a new kind of generated
  attribute must say how it is rebuilt).

The rebuilt code is the same code (generated from the same source, constants and sympy
expressions), so a loaded or deep-copied env continues bitwise like the original
(tests/envs/test_pickle.py, over every registered env and variant, single and vector).
"""

from __future__ import annotations

import functools
import sys
import types
from typing import Any, ClassVar

__all__ = ["Rebuildable", "is_generated_code"]

#: key of the pickled state listing the attributes left out
_LEFT_OUT = "__left_out__"


def _reachable(fn: Any) -> bool:
    """True if pickle can store `fn` by reference (module + qualified name give it back)."""
    obj = sys.modules.get(getattr(fn, "__module__", None) or "")
    for part in getattr(fn, "__qualname__", "<?>").split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            return False
    return obj is fn


def is_generated_code(value: Any) -> bool:
    """True for code made at run time: a function not reachable by name (generated source,
    a lambdified expression, a closure), a bound method or partial of one, or a tuple/list
    holding one."""
    if isinstance(value, types.FunctionType):
        return not _reachable(value)
    if isinstance(value, types.MethodType):
        return is_generated_code(value.__func__)
    if isinstance(value, functools.partial):
        return is_generated_code(value.func)
    if isinstance(value, (tuple, list)):
        return any(is_generated_code(v) for v in value)
    return False


class Rebuildable:
    """Mixin: pickle/deepcopy without the generated code, rebuilt on loading (module doc)."""

    #: attributes always left out of the pickled state and restored by `_rebuild`
    _derived: ClassVar[tuple[str, ...]] = ()

    def __getstate__(self) -> dict[str, Any]:
        derived = set(self._derived)
        state, left_out = {}, []
        for k, v in self.__dict__.items():
            if k in derived or is_generated_code(v):
                left_out.append(k)
            else:
                state[k] = v
        state[_LEFT_OUT] = tuple(left_out)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        left_out = state.pop(_LEFT_OUT, ())
        self.__dict__.update(state)
        self._rebuild()
        cls = type(self)
        for name in left_out:
            if name not in self.__dict__ and not isinstance(getattr(cls, name, None), functools.cached_property):
                raise TypeError(f"{cls.__name__}.{name} holds generated code that {cls.__name__}._rebuild does not restore")

    def _rebuild(self) -> None:
        """Recompute the attributes left out of the pickled state (default: none; cached
        properties recompute themselves on first use)."""
