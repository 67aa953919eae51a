"""Every public module, class, function and method of the package has a docstring."""

from __future__ import annotations

import inspect
from types import ModuleType

import fechner
import fechner.client
import fechner.discount
import fechner.errors
import fechner.gym
import fechner.models
import fechner.retry

MODULES: list[ModuleType] = [
    fechner,
    fechner.client,
    fechner.discount,
    fechner.errors,
    fechner.gym,
    fechner.models,
    fechner.retry,
]


def undocumented() -> list[str]:
    missing = []
    for module in MODULES:
        if not inspect.getdoc(module):
            missing.append(module.__name__)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            if not obj.__doc__:
                missing.append(f"{module.__name__}.{name}")
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if attr.startswith("_"):
                        continue
                    fn = member.fget if isinstance(member, property) else member
                    if isinstance(fn, (classmethod, staticmethod)):
                        fn = fn.__func__
                    if inspect.isfunction(fn) and not fn.__doc__:
                        missing.append(f"{module.__name__}.{name}.{attr}")
    return missing


def test_every_public_function_has_a_docstring() -> None:
    assert undocumented() == []
