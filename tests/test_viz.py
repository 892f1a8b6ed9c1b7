import numpy as np
from PIL import Image

from crossmap.viz import render_shape_grid

from conftest import grid_rig


def test_shape_grid_renders_every_panel(tmp_path):
    rig = grid_rig(n_shapes=3)
    path = render_shape_grid(rig, tmp_path / "grid.png", cols=2, panel=(120, 100))
    img = np.asarray(Image.open(path).convert("RGB")).astype(float)
    assert img.shape == (2 * 100, 2 * 120, 3)
    for r in range(2):
        for c in range(2):
            tile = img[r * 100:(r + 1) * 100, c * 120:(c + 1) * 120]
            assert tile.std() > 5, f"panel {r},{c} is blank"
