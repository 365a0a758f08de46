"""Shrink a GIF written by ``patrol-env run --animate`` for the README and the docs site.

Resizes every frame and maps it onto one palette that keeps the renderer's exact robot, link
and belief colours (``patrol_env.render``), so the file stays a few hundred KB.
``docs/assets/episode.gif`` was made with::

    M=../shared/maps/patrolling_sim
    patrol-env run --alg SEBS --map $M/cumberland.graph --robots 8 --noise 0.1 \
        --duration 1200 --seed 0 --anomalies 30 --start-vertices 30,0,12,22,33,4,26,6 \
        --animate /tmp/episode.gif --frames 30 --fps 3
    python docs/assets/shrink_gif.py /tmp/episode.gif docs/assets/episode.gif 640
"""

import sys

from matplotlib import colormaps
from matplotlib.colors import to_rgb
from PIL import Image, ImageSequence

from patrol_env.render import BELIEF_CMAP, LINK, ROBOT_COLOURS

src, dst, W = sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 640
im = Image.open(src)
dur = im.info.get("duration", 250)
frames = [f.convert("RGB") for f in ImageSequence.Iterator(im)]
H = round(frames[0].height * W / frames[0].width)
frames = [f.resize((W, H), Image.LANCZOS) for f in frames]
cols = [tuple(round(255 * c) for c in to_rgb(x)) for x in (*ROBOT_COLOURS, LINK, "k", "w")]
cols += [(g, g, g) for g in range(0, 256, 8)]
cm = colormaps[BELIEF_CMAP]
cols += [tuple(round(255 * c) for c in cm(i / 95)[:3]) for i in range(96)]
mont = Image.new("RGB", (W, H * 3))
for k, i in enumerate((0, len(frames) // 2, -1)):
    mont.paste(frames[i], (0, H * k))
extra = mont.quantize(colors=256 - len(cols), method=Image.Quantize.MEDIANCUT).getpalette()
flat = [v for c in cols for v in c] + extra[: 3 * (256 - len(cols))]
pal = Image.new("P", (1, 1))
pal.putpalette(flat + [0] * (768 - len(flat)))
q = [f.quantize(palette=pal, dither=Image.Dither.NONE) for f in frames]
q[0].save(dst, save_all=True, append_images=q[1:], duration=dur, loop=0, optimize=True)
