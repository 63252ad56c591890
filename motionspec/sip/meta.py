"""Labels of the certificate rows: which value component each row guards, in which family."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CertificateMeta:
    """Per certificate row: label, family, index of the pointwise value component it guards
    (over all pointwise terms), the factor from its unit to that component's and the
    normalised time window in which the row must hold."""

    labels: tuple[str, ...]
    families: tuple[str, ...]
    component: tuple[int, ...]
    scale: tuple[float, ...]
    windows: tuple[tuple[float, float], ...]
