"""Catalogue of low-voltage cable types (positive-sequence data per km).

The values are public catalogue data of 0.6/1 kV PVC-insulated four-core aluminium cables NAYY-J/-O
(sector-shaped conductors, ``SE``), as listed in manufacturers' data sheets:

- ``r_ohm_per_km``: maximum DC conductor resistance at 20 °C of an aluminium class-2 conductor per
  IEC 60228 (50 mm²: 0.641, 95 mm²: 0.320, 150 mm²: 0.206, 240 mm²: 0.125 ohm/km). Operating
  temperature is not modelled (documented in ``docs/feeder.md``).
- ``x_ohm_per_km``: positive-sequence reactance at 50 Hz of the four-core cable, data-sheet value.
- ``c_nf_per_km``: operating capacitance, data-sheet value (negligible at 400 V: about 13 var per km).
- ``i_max_a``: current rating laid in ground, 20 °C soil, load factor 0.7, per DIN VDE 0276-603.

A feeder file may use any of these names in a line's ``cable_type`` or give ``r_ohm_per_km``,
``x_ohm_per_km`` (and optionally ``c_nf_per_km``, ``i_max_a``) explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CableType:
    """One cable type, positive-sequence values per unit length.

    Attributes
    ----------
    name : str
        Catalogue name, e.g. ``"NAYY 4x150 SE"``.
    r_ohm_per_km : float
        Series resistance [ohm/km].
    x_ohm_per_km : float
        Series reactance at 50 Hz [ohm/km].
    c_nf_per_km : float
        Shunt (operating) capacitance [nF/km].
    i_max_a : float
        Thermal current rating [A].
    """

    name: str
    r_ohm_per_km: float
    x_ohm_per_km: float
    c_nf_per_km: float
    i_max_a: float


CABLE_TYPES: dict[str, CableType] = {
    c.name: c
    for c in (
        CableType("NAYY 4x50 SE", r_ohm_per_km=0.641, x_ohm_per_km=0.085, c_nf_per_km=210.0, i_max_a=179.0),
        CableType("NAYY 4x95 SE", r_ohm_per_km=0.320, x_ohm_per_km=0.082, c_nf_per_km=250.0, i_max_a=264.0),
        CableType("NAYY 4x150 SE", r_ohm_per_km=0.206, x_ohm_per_km=0.080, c_nf_per_km=260.0, i_max_a=319.0),
        CableType("NAYY 4x240 SE", r_ohm_per_km=0.125, x_ohm_per_km=0.079, c_nf_per_km=280.0, i_max_a=408.0),
    )
}
"""Cable types known by name in feeder files."""


def get_cable_type(name: str) -> CableType:
    """Return the catalogue entry ``name``.

    Parameters
    ----------
    name : str
        Catalogue name, e.g. ``"NAYY 4x95 SE"``.

    Returns
    -------
    CableType

    Raises
    ------
    KeyError
        If ``name`` is not in :data:`CABLE_TYPES`.
    """
    try:
        return CABLE_TYPES[name]
    except KeyError:
        raise KeyError(f"unknown cable type {name!r}; known: {sorted(CABLE_TYPES)}") from None
