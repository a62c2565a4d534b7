"""A dough: its water and mass, and the simulator's material (Table I is in configs/paper.yaml)."""

from __future__ import annotations

import math

from pydantic import Field

from .base import Frozen
from .sim import MaterialConfig


class DoughConfig(Frozen):
    """One portion of Play-Doh at one hydration (paper Sec. V-C, Table I)."""

    name: str = Field(..., min_length=1, max_length=100, description="dough label, e.g. A")
    water_g: float = Field(..., ge=0, le=1000, description="water kneaded into the portion (g; at most 1 kg)")
    mass_kg: float = Field(
        0.05, ge=0.001, le=10, description="portion mass (kg); the paper used 50 g (1 g to 10 kg)"
    )
    density_kg_m3: float = Field(
        1400.0,
        ge=100,
        le=10000,
        description="Play-Doh density; student measurements give 1250-1530 kg/m^3 (100 to 10000)",
    )
    material: MaterialConfig = Field(default_factory=MaterialConfig)

    @property
    def volume_m3(self) -> float:
        return self.mass_kg / self.density_kg_m3

    @property
    def ball_radius_m(self) -> float:
        return (3.0 * self.volume_m3 / (4.0 * math.pi)) ** (1.0 / 3.0)

    @property
    def ball_diameter_m(self) -> float:
        """The fresh ball's own length (m): the shortest log it can be rolled into is longer."""
        return 2.0 * self.ball_radius_m
