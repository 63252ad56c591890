"""A spatial index of normalised targets: the points near a target without a scan of all."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NearIndex:
    """Points of [0, 1]^d (normalised targets, by column) bucketed on a lattice of cells a
    little wider than ``radius``, so that the points within ``radius`` of a target (in
    every coordinate) are found among the 3^d cells around it, not among all points: on
    the kick's 152-box atlas (23,881 covered targets) 35-60 us a query against 50-75 us
    for a scan of all."""

    points: np.ndarray  # (d, n)
    radius: float
    width: float
    shape: tuple[int, ...]
    order: np.ndarray  # point indices, by cell
    starts: np.ndarray  # cell c holds order[starts[c]:starts[c + 1]]

    @classmethod
    def build(cls, points: np.ndarray, radius: float) -> NearIndex:
        """The index of ``points`` (d x n, each in [0, 1]) for queries of ``radius``."""
        # Wider than the radius by far more than rounding: a point within the radius is
        # then at most one cell away from the target's, whatever the rounding of the
        # divisions.
        width = radius * (1 + 1e-6)
        shape = tuple([int(1.0 / width) + 1] * points.shape[0])
        keys = cls._keys(points, width, shape)
        order = np.argsort(keys, kind="stable")
        starts = np.searchsorted(keys[order], np.arange(math.prod(shape) + 1))
        return cls(points, radius, width, shape, order, starts)

    @staticmethod
    def _cells(points: np.ndarray, width: float, shape: Sequence[int]) -> np.ndarray:
        cells = np.floor(points / width).astype(np.int64)
        return np.clip(cells, 0, np.array(shape)[:, None] - 1)

    @classmethod
    def _keys(cls, points: np.ndarray, width: float, shape: Sequence[int]) -> np.ndarray:
        return np.ravel_multi_index(cls._cells(points, width, shape), tuple(shape))

    def within(self, unit: Sequence[float]) -> np.ndarray:
        """Indices of the points within :attr:`radius` of ``unit`` in every coordinate."""
        # Plain Python on the few cells (a query is a few dozen microseconds of overhead
        # otherwise). A target outside [0, 1] is clipped to the cells at the border: the
        # points there are still tested exactly below.
        cell = [min(max(math.floor(v / self.width), 0), n - 1)
                for v, n in zip(unit, self.shape, strict=True)]
        *head, last = [range(max(c - 1, 0), min(c + 2, n))
                       for c, n in zip(cell, self.shape, strict=True)]
        slices = []
        for lead in itertools.product(*head):  # the last axis's cells are contiguous
            key = 0
            for c, n in zip(lead, self.shape, strict=False):
                key = key * n + c
            key *= self.shape[-1]
            slices.append(self.order[self.starts[key + last[0]]:self.starts[key + last[-1] + 1]])
        rows = slices[0] if len(slices) == 1 else np.concatenate(slices)
        near = np.ones(len(rows), dtype=bool)
        for column, v in zip(self.points[:, rows], unit, strict=True):
            near &= np.abs(column - v) <= self.radius
        return rows[near]
