"""Worlds the loop can talk to; see `base.Backend` and its capabilities."""

from .base import Backend, Palpates, PressesIndenter, RevealsTruth, require
from .factory import make_backend

__all__ = ["Backend", "Palpates", "PressesIndenter", "RevealsTruth", "make_backend", "require"]
