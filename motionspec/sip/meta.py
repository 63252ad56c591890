"""Labels of the certificate rows: which value component each row guards, in which family."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CertificateMeta:
    """Per certificate row: label, family, index of the pointwise value component it guards
    (over all pointwise terms), the factor from its unit to that component's and the
    normalised time window in which the row must hold, and the unit of the row's value
    (the ZMP's rows are moments, N m, and a force, N: not the term's m)."""

    labels: tuple[str, ...]
    families: tuple[str, ...]
    component: tuple[int, ...]
    scale: tuple[float, ...]
    windows: tuple[tuple[float, float], ...]
    units: tuple[str, ...] = ()

    def family_units(self, linear=()) -> dict[str, str]:
        """Family -> unit of its rows' values (the first row's), with the ``linear`` terms'
        families in their terms' units."""
        out = {t.family: t.unit for t in linear}
        for family, unit in zip(self.families, self.units, strict=False):
            out.setdefault(family, unit)
        return out
