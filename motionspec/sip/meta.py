"""Labels of the certificate rows: which value component each row guards, in which family."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CertificateMeta:
    """Per certificate row: label, family, index of the pointwise value component it guards
    (over all pointwise terms) and the factor from its unit to that component's."""

    labels: tuple[str, ...]
    families: tuple[str, ...]
    component: tuple[int, ...]
    scale: tuple[float, ...]
