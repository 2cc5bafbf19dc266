"""docs/images/layouts.png: pool4, pool4-test and six random layouts around pool4 (seed 0), from above;
with ``--barriers``, docs/images/barrier_layouts.png: pool4, pool4-test and six barrier layouts
(``env.layouts.barrier_fraction=1``, the default rows and doors).

Usage: .venv/bin/python scripts/layouts_figure.py [--barriers] [OUT.png]
"""

import sys

from PIL import Image

from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.layouts import LayoutConfig, random_layout
from cuprl.sim.world import load_world
from cuprl.viz import top_view, with_caption

args = sys.argv[1:]
barriers = "--barriers" in args
args = [a for a in args if a != "--barriers"]
base = load_world("pool4")
drawn = LayoutConfig(enabled=True, base_fraction=0.0, barrier_fraction=1.0 if barriers else 0.0)
kind = "barrier layout" if barriers else "random layout"
worlds = [("pool4 (trained)", base), ("pool4-test (held out)", load_world("pool4-test"))]
worlds += [(f"{kind} {i}", random_layout(base, drawn, 0, i)) for i in range(6)]
tiles = [with_caption(top_view(SceneGeometry.from_world(w)), name) for name, w in worlds]
w, h = tiles[0].size
sheet = Image.new("RGB", (4 * w, 2 * h), "white")
for k, tile in enumerate(tiles):
    sheet.paste(tile, ((k % 4) * w, (k // 4) * h))
default = "docs/images/barrier_layouts.png" if barriers else "docs/images/layouts.png"
sheet.save(args[0] if args else default)
