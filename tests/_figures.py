"""What a PNG figure shows: its size and the colours of the series drawn in each panel."""
import numpy as np
from matplotlib import colors as mcolors
from matplotlib import image


def read(path):
    """(h, w, 3) floats in [0, 1] of a PNG."""
    img = np.asarray(image.imread(path), float)
    return img[..., :3]


def count(img, colour, tol=0.06):
    """Pixels within ``tol`` (per channel) of a matplotlib colour ('tab:blue', '0.4', '#d62728' ...), or of
    ``(colour, alpha)`` drawn with that alpha on white."""
    colour, alpha = colour if isinstance(colour, tuple) else (colour, 1.0)
    rgb = alpha * np.array(mcolors.to_rgb(colour)) + (1.0 - alpha)
    return int(np.count_nonzero(np.all(np.abs(img - rgb) <= tol, axis=-1)))


def assert_drawn(path, size, panels, colours, least=30):
    """The PNG is ``size`` (w, h) pixels and each of ``panels`` side-by-side panels shows every colour."""
    img = read(path)
    assert (img.shape[1], img.shape[0]) == tuple(size), img.shape
    w = img.shape[1] // panels
    for k in range(panels):
        part = img[:, k * w:(k + 1) * w]
        for c in colours:
            assert count(part, c) >= least, (path, k, c, count(part, c))
