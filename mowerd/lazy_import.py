"""Backends named ``"module:attribute"`` and imported only when first used (python-can style)."""

from __future__ import annotations

import importlib
from typing import Any


def load(target: str) -> Any:
    """Import the module of ``target`` (``"package.module:attribute"``) and return the attribute."""
    module_name, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module_name), attribute)
