#!/usr/bin/env python3
"""Re-expresses a Gems room with elements: `with-elements.py SIZE K` writes
gems-room-SIZE-eK.gn from gems-room-SIZE.gn. Each surface but the light, whose U x V
patches become patches of about K x K elements: per side, P = round(U / K) patches of
round(U / P) elements. The light, which reflects nothing, needs no elements: its U x V
patches become round(U / 2) x round(V / 2) (their four shadow rays each sample its
visibility). Adds `overshoot 1.2` to gn_render."""
import re
import sys
from pathlib import Path

size, k = sys.argv[1], int(sys.argv[2])
here = Path(__file__).parent
lines = (here / f"gems-room-{size}.gn").read_text().splitlines()
patches = elements = 0
out = []
for line in lines:
    m = re.match(r"(gn_model (\S+) recsurface \{.*\}) subdivide (\d+) (\d+) (material \S+)$", line)
    if m:
        u, v = int(m.group(3)), int(m.group(4))
        if m.group(2) == "light":
            pu, pv = max(1, round(u / 2)), max(1, round(v / 2))
            line = f"{m.group(1)} subdivide {pu} {pv} {m.group(5)}"
            patches += pu * pv
            elements += pu * pv
        else:
            pu, pv = max(1, round(u / k)), max(1, round(v / k))
            eu, ev = max(1, round(u / pu)), max(1, round(v / pv))
            line = f"{m.group(1)} subdivide {pu} {pv} elements {eu} {ev} {m.group(5)}"
            patches += pu * pv
            elements += pu * pv * eu * ev
    if line.startswith("gn_render"):
        line += " overshoot 1.2"
    if line.startswith("# 18 rectangles"):
        line = (
            f"# 18 rectangles; {patches} patches, {elements} elements: the {size} room re-expressed with elements\n"
            f"# (each surface but the light split into patches of about {k} x {k} elements; the light, which\n"
            "# reflects nothing, as half as many patches each way: they sample its visibility). Overshooting shots."
        )
    out.append(line)
text = "\n".join(out) + "\n"
# The header was written before the counts were known: put them in.
text = re.sub(r"# 18 rectangles; \d+ patches, \d+ elements", f"# 18 rectangles; {patches} patches, {elements} elements", text)
(here / f"gems-room-{size}-e{k}.gn").write_text(text)
print(f"gems-room-{size}-e{k}.gn: {patches} patches, {elements} elements")
