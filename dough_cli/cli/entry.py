"""The `dough` console script: pin the floating-point kernels, then load the command line.

This module must stay free of imports that load numpy (directly or through the package), because
numpy and OpenBLAS read the pin only when they load."""

from __future__ import annotations


def main() -> None:
    """Console-script entry point (`dough`)."""
    from ..cpu import pin_kernels

    pin_kernels()
    from .app import app

    app(prog_name="dough")
