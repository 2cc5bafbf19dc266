"""docs/images/layouts.png: pool4, pool4-test and six random layouts around pool4 (seed 0), from above.

Usage: .venv/bin/python scripts/layouts_figure.py [OUT.png]
"""

import sys

from PIL import Image

from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.layouts import LayoutConfig, random_layout
from cuprl.sim.world import load_world
from cuprl.viz import top_view, with_caption

base = load_world("pool4")
drawn = LayoutConfig(enabled=True, base_fraction=0.0)
worlds = [("pool4 (trained)", base), ("pool4-test (held out)", load_world("pool4-test"))]
worlds += [(f"random layout {i}", random_layout(base, drawn, 0, i)) for i in range(6)]
tiles = [with_caption(top_view(SceneGeometry.from_world(w)), name) for name, w in worlds]
w, h = tiles[0].size
sheet = Image.new("RGB", (4 * w, 2 * h), "white")
for k, tile in enumerate(tiles):
    sheet.paste(tile, ((k % 4) * w, (k // 4) * h))
sheet.save(sys.argv[1] if len(sys.argv) > 1 else "docs/images/layouts.png")
