"""Jobs for the tests of :mod:`fmi_pd.children`: module-level, so that children can import them."""

from __future__ import annotations

import ctypes
import os
import time

from fmi_pd.errors import InputError

__all__ = ["double", "refuse", "fail", "segfault", "exit_3", "sleep"]


def double(x: float) -> float:
    return 2 * x


def refuse(what: str) -> None:
    raise InputError(f"{what}: refused\non two lines")


def fail() -> None:
    raise ZeroDivisionError("division by zero")


def segfault() -> None:
    ctypes.string_at(0)  # reads address 0: SIGSEGV


def exit_3() -> None:
    os._exit(3)


def sleep(seconds: float) -> float:
    time.sleep(seconds)
    return seconds
