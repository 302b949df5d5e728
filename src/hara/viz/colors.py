"""Colours of what is not a label: the gaze ray, the skeleton, heatmap values.

Label colours are never defined here: they come from :meth:`hara.labels.LabelVocabulary.color`,
the one place every plot, the 3D view and the labeling tool take them from.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

#: The gaze ray, RGB 0..1: a gold that no label palette entry is close to.
GAZE_COLOR: tuple[float, float, float] = (0.95, 0.75, 0.0)
#: The skeleton when the frame has no label to colour it with, RGB 0..1.
SKELETON_COLOR: tuple[float, float, float] = (0.25, 0.25, 0.30)
#: The matplotlib colormap heatmap values (0..1) are drawn with, in both views.
HEATMAP_COLORMAP = "inferno"


def rgba_u8(colors: npt.ArrayLike, *, alpha: float | None = None) -> NDArray[np.uint8]:
    """Colours as 8-bit RGBA, the form Rerun stores.

    Parameters
    ----------
    colors : array_like, shape (..., 3) or (..., 4)
        RGB or RGBA in 0..1.
    alpha : float, optional
        Replaces the alpha (0..1); default: the colour's own, or opaque for RGB.

    Returns
    -------
    ndarray of uint8, shape (..., 4)
    """
    values = np.asarray(colors, dtype=np.float64)
    if values.shape[-1] == 3:
        values = np.concatenate([values, np.ones((*values.shape[:-1], 1))], axis=-1)
    if alpha is not None:
        values = values.copy()
        values[..., 3] = alpha
    return np.asarray(np.round(np.clip(values, 0.0, 1.0) * 255.0), dtype=np.uint8)


def packed_rgba(colors: npt.ArrayLike) -> NDArray[np.uint32]:
    """8-bit RGBA packed as 0xRRGGBBAA, the way a ``.rrd`` file stores a colour.

    Parameters
    ----------
    colors : array_like, shape (..., 3) or (..., 4)
        RGB or RGBA in 0..1.
    """
    u8 = rgba_u8(colors).astype(np.uint32)
    return np.asarray((u8[..., 0] << 24) | (u8[..., 1] << 16) | (u8[..., 2] << 8) | u8[..., 3], dtype=np.uint32)


def heat_colors(values: npt.ArrayLike, *, alpha: float = 0.85) -> NDArray[np.uint8]:
    """Heatmap values (0..1) as 8-bit RGBA through :data:`HEATMAP_COLORMAP`; NaN is transparent.

    Parameters
    ----------
    values : array_like, shape (...,)
    alpha : float
        Opacity of a cell with value 1; lower values fade towards ``alpha / 3``.

    Returns
    -------
    ndarray of uint8, shape (..., 4)
    """
    from matplotlib import colormaps

    data = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(data)
    clipped = np.clip(np.where(finite, data, 0.0), 0.0, 1.0)
    rgba = np.asarray(colormaps[HEATMAP_COLORMAP](clipped), dtype=np.float64)
    rgba[..., 3] = np.where(finite, alpha * (1.0 + 2.0 * clipped) / 3.0, 0.0)
    return rgba_u8(rgba)
