"""Height, gamma and discriminant functions on a grid of shapes (the paper's Figs. 9-27 backgrounds)."""
from dataclasses import dataclass

import numpy as np


@dataclass
class ModelMaps:
    """phi1, phi2: (n,) axes; F, G: (n, n, 3) height and gamma functions, indexed [i2, i1] (rows phi2,
    as an image); discriminant: (n, n), > 0 where two directions keep rho constant; margin: (n, n)
    distance to the singular set; singular: (n, n) bool, where F, G and discriminant are NaN."""

    phi1: np.ndarray
    phi2: np.ndarray
    F: np.ndarray
    G: np.ndarray
    discriminant: np.ndarray
    margin: np.ndarray
    singular: np.ndarray


def model_maps(model, phi1_range=(-np.pi, np.pi), phi2_range=(-np.pi, np.pi), n=201):
    """Evaluate the model on an n x n grid, vectorised; singular points are flagged, not dropped."""
    phi1, phi2 = np.linspace(*phi1_range, n), np.linspace(*phi2_range, n)
    grid = np.stack(np.meshgrid(phi1, phi2), axis=-1)            # [i2, i1, :]
    pt = model.evaluate_fast(grid, strict=False)
    F = np.where(pt.singular[..., None], np.nan, model.height_fast(grid))
    return ModelMaps(phi1=phi1, phi2=phi2, F=F, G=pt.G, discriminant=model.discriminant(pt.Sigma),
                     margin=pt.margin, singular=pt.singular)
