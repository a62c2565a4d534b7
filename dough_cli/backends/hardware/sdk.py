"""The vendors' libraries, imported only when a rig device is built (never at package import, never
by the dry run): a missing `hardware` extra is one line with the command that installs it."""

from __future__ import annotations

import ctypes
import importlib
from types import ModuleType

from ...errors import ConfigError

INSTALL = "pip install -e '.[hardware]' (or: make install-hardware)"


def _missing(device: str, package: str, exc: BaseException) -> ConfigError:
    return ConfigError(
        f"{device}: the Python package {package} is not available ({exc}); install it: {INSTALL}"
    )


def rtde() -> tuple[ModuleType, ModuleType]:
    """(rtde_control, rtde_receive) of ur-rtde 1.6.5."""
    try:
        return importlib.import_module("rtde_control"), importlib.import_module("rtde_receive")
    except ImportError as exc:
        raise _missing("arm", "ur-rtde", exc) from None


def rtde_receive() -> ModuleType:
    try:
        return importlib.import_module("rtde_receive")
    except ImportError as exc:
        raise _missing("arm", "ur-rtde", exc) from None


def netft() -> ModuleType:
    """pynetft 2.1.3 (ATI Net F/T RDT)."""
    try:
        return importlib.import_module("pynetft")
    except ImportError as exc:
        raise _missing("force sensor", "pynetft", exc) from None


def realsense() -> ModuleType:
    """pyrealsense2 2.54.2. It needs libusb-1.0: the system's (Debian: libusb-1.0-0) if there is
    one, else the copy the `libusb-package` wheel ships, loaded globally before the import."""
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as first:
        if "libusb" not in str(first):
            raise _missing("camera", "pyrealsense2", first) from None
        try:
            libusb_package = importlib.import_module("libusb_package")
            ctypes.CDLL(str(libusb_package.get_library_path()), mode=ctypes.RTLD_GLOBAL)
            return importlib.import_module("pyrealsense2")
        except (ImportError, OSError, TypeError) as exc:
            raise ConfigError(
                f"camera: pyrealsense2 needs libusb-1.0 ({exc}); install the system package libusb-1.0-0 "
                f"or the hardware extra: {INSTALL}"
            ) from None
