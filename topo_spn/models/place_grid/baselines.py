"""Simple completion baselines for the place grid, to put the SPN's MPE accuracy in context.

* :class:`CellPrior`: each occluded cell takes the state most often seen *at that cell* in
  the training grids. It knows where things usually are in the (aligned) grid, nothing of
  the query's own content.
* :func:`neighbour_vote`: occluded cells take the majority state of their observed (or
  already filled) 8-neighbours, growing inwards from the occlusion's border. It knows the
  query's local content, nothing learnt.
"""

from __future__ import annotations

import numpy as np

from topo_spn.models.place_grid.projection import LATENT, GridSpec


class CellPrior:
    """Per-cell most frequent training state (ties: the lower state index)."""

    def __init__(self, training_values: np.ndarray, num_states: int) -> None:
        """``training_values`` [M, cells] of fully observed training grids."""
        values = np.asarray(training_values)
        if values.ndim != 2 or values.size == 0 or values.min() < 0 or values.max() >= num_states:
            raise ValueError(f"training grids must be [M, cells] states in [0, {num_states}), got {values.shape}")
        counts = np.zeros((values.shape[1], num_states), dtype=np.int64)
        np.add.at(counts, (np.broadcast_to(np.arange(values.shape[1]), values.shape), values), 1)
        self.prediction = counts.argmax(axis=1)

    def complete(self, query: np.ndarray) -> np.ndarray:
        """``query`` [..., cells] with :data:`LATENT` where occluded -> completed copy."""
        query = np.asarray(query)
        return np.where(query == LATENT, np.broadcast_to(self.prediction, query.shape), query)


def neighbour_vote(query: np.ndarray, spec: GridSpec, num_states: int, fallback: int) -> np.ndarray:
    """Fill :data:`LATENT` cells of one grid ``query`` [cells] by repeated 8-neighbour
    majority (ties: the lower state), in waves from the observed cells; cells no wave
    reaches (nothing observed at all) take ``fallback``."""
    image = np.asarray(query).reshape(spec.rows, spec.cols).copy()
    while (image == LATENT).any():
        padded = np.pad(image, 1, constant_values=LATENT)
        votes = np.zeros((spec.rows, spec.cols, num_states), dtype=np.int64)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr or dc:
                    window = padded[1 + dr : 1 + dr + spec.rows, 1 + dc : 1 + dc + spec.cols]
                    known = window != LATENT
                    r, c = np.nonzero(known)
                    np.add.at(votes, (r, c, window[known]), 1)
        frontier = (image == LATENT) & (votes.sum(axis=2) > 0)
        if not frontier.any():
            image[image == LATENT] = fallback
            break
        image[frontier] = votes[frontier].argmax(axis=1)
    return image.reshape(-1)
