"""Deterministic printed-label textures for the HOPE stand-ins (RGB uint8, ``TEX_SIZE`` square).

Each texture follows the UV atlas of ``shapes.py``: boxes and cartons get one cell per face, solids of
revolution a side band that wraps around plus two cap cells. Every region is drawn at the physical aspect
ratio of the surface it covers and then resized into its cell, so text and circles are not stretched on
the model. The labels are deliberately asymmetric: the front (name, logo, product graphic) differs from the
back (nutrition block, barcode), left from right side and top from bottom, so that an object's pose is
observable under rotation about its axis and under 180-degree flips of a box.

Drawing uses Pillow only (its bundled scalable font when FreeType is available, the bitmap font scaled up
otherwise) and a ``numpy.random.Generator`` seeded by the object id: the same object gives the same pixels.
"""

from __future__ import annotations

import functools
import math
import re

import numpy as np
from PIL import Image, ImageDraw, ImageFont, features

from poserender.catalog import HopeObject
from synth.objects.shapes import BOX_CELLS, REV_CELLS, TEX_SIZE, carton_levels, cell_pixels, side_layout

RGB = tuple[int, int, int]

# name -> (base, secondary, accent, ink): loosely the colours of the real packages.
PALETTES: dict[str, tuple[RGB, RGB, RGB, RGB]] = {
    "AlphabetSoup": ((200, 30, 40), (245, 240, 230), (230, 180, 40), (255, 255, 255)),
    "BBQSauce": ((90, 40, 20), (230, 120, 30), (250, 220, 160), (255, 240, 200)),
    "Butter": ((250, 215, 70), (255, 250, 235), (30, 90, 160), (30, 60, 120)),
    "Cherries": ((170, 20, 50), (250, 235, 235), (40, 120, 50), (255, 255, 255)),
    "ChocolatePudding": ((95, 55, 30), (240, 200, 120), (200, 40, 40), (255, 240, 220)),
    "Cookies": ((30, 70, 160), (250, 200, 60), (150, 80, 30), (255, 255, 255)),
    "Corn": ((40, 130, 60), (250, 215, 40), (240, 240, 230), (255, 255, 255)),
    "CreamCheese": ((150, 175, 200), (250, 250, 250), (20, 50, 110), (20, 40, 90)),
    "GranolaBars": ((60, 120, 50), (230, 190, 110), (200, 80, 30), (255, 255, 255)),
    "GreenBeans": ((30, 110, 60), (230, 240, 220), (120, 190, 70), (255, 255, 255)),
    "Ketchup": ((210, 25, 30), (250, 250, 245), (40, 120, 40), (255, 255, 255)),
    "MacaroniAndCheese": ((35, 80, 170), (250, 150, 30), (250, 230, 90), (255, 255, 255)),
    "Mayo": ((245, 242, 230), (30, 60, 140), (230, 190, 40), (30, 50, 120)),
    "Milk": ((245, 248, 252), (30, 100, 200), (120, 190, 240), (20, 60, 150)),
    "Mushrooms": ((120, 80, 50), (240, 230, 210), (60, 120, 60), (255, 250, 240)),
    "Mustard": ((245, 200, 20), (200, 40, 30), (60, 40, 20), (150, 30, 20)),
    "OrangeJuice": ((250, 140, 20), (255, 245, 225), (60, 150, 50), (255, 255, 255)),
    "Parmesan": ((30, 110, 50), (250, 220, 80), (230, 40, 40), (255, 250, 230)),
    "Peaches": ((245, 150, 80), (255, 240, 220), (180, 60, 40), (255, 255, 255)),
    "PeasAndCarrots": ((60, 140, 50), (245, 130, 30), (245, 245, 230), (255, 255, 255)),
    "Pineapple": ((245, 210, 40), (40, 120, 60), (200, 120, 30), (40, 80, 40)),
    "Popcorn": ((200, 30, 40), (250, 230, 140), (30, 30, 30), (255, 240, 200)),
    "Raisins": ((180, 20, 40), (250, 230, 180), (110, 50, 100), (255, 255, 255)),
    "SaladDressing": ((240, 240, 225), (40, 130, 70), (220, 80, 40), (30, 90, 50)),
    "Spaghetti": ((20, 60, 150), (245, 245, 240), (220, 40, 40), (255, 255, 255)),
    "TomatoSauce": ((190, 20, 30), (60, 140, 60), (250, 235, 200), (255, 255, 255)),
    "Tuna": ((30, 90, 170), (245, 245, 240), (240, 180, 30), (255, 255, 255)),
    "Yogurt": ((250, 250, 250), (230, 90, 140), (120, 60, 160), (200, 40, 100)),
}
METAL: RGB = (178, 180, 186)
METAL_DARK: RGB = (128, 130, 138)
WHITE: RGB = (250, 250, 248)
BLACK: RGB = (20, 20, 22)
_PX_PER_M = 4000.0  # drawing resolution before resizing into the atlas (4 px / mm)


def _shade(c: RGB, f: float) -> RGB:
    """Darken (f < 1) or lighten (f > 1, towards white) a colour."""
    if f <= 1.0:
        return tuple(int(round(v * f)) for v in c)  # type: ignore[return-value]
    t = min(f - 1.0, 1.0)
    return tuple(int(round(v + (255 - v) * t)) for v in c)  # type: ignore[return-value]


def _words(name: str) -> list[str]:
    """Split CamelCase: ``"MacaroniAndCheese"`` -> ``["Macaroni", "And", "Cheese"]``, ``"BBQSauce"`` ->
    ``["BBQ", "Sauce"]``."""
    return re.findall(r"[A-Z]+(?![a-z])|[A-Z][a-z]*|[a-z]+|\d+", name)


@functools.lru_cache(maxsize=8)
def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    if features.check("freetype2"):
        return ImageFont.load_default(size=size)
    return ImageFont.load_default()


def _text_image(lines: list[str], fill: RGB) -> Image.Image:
    """The text (one entry per line, centred) as a tight RGBA image, drawn at a 64 px nominal size."""
    scalable = features.check("freetype2")
    font = _font(64)
    spacing = 10 if scalable else 2
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    text = "\n".join(lines)
    bb = probe.multiline_textbbox((0, 0), text, font=font, spacing=spacing, align="center")
    x0, y0, x1, y1 = (math.floor(bb[0]), math.floor(bb[1]), math.ceil(bb[2]), math.ceil(bb[3]))
    im = Image.new("RGBA", (x1 - x0 + 4, y1 - y0 + 4), (0, 0, 0, 0))
    ImageDraw.Draw(im).multiline_text(
        (2 - x0, 2 - y0), text, font=font, fill=fill + (255,), spacing=spacing, align="center"
    )
    if not scalable:  # the bitmap font is tiny: scale it up
        im = im.resize((im.width * 6, im.height * 6), Image.Resampling.NEAREST)
    return im


def _paste_text(
    img: Image.Image,
    text: str | list[str],
    box: tuple[int, int, int, int],
    fill: RGB,
    rotate: int = 0,
    max_lines: int = 3,
) -> None:
    """Draw ``text`` as large as fits in ``box`` (x0, y0, x1, y1), centred, optionally rotated by 90s.

    A CamelCase name is broken into up to ``max_lines`` lines, whichever layout gives the largest letters.
    """
    x0, y0, x1, y1 = box
    bw, bh = max(1, x1 - x0), max(1, y1 - y0)
    if isinstance(text, str):
        words = _words(text) or [text]
        layouts = []
        for n in range(1, min(max_lines, len(words)) + 1):
            per = -(-len(words) // n)
            layouts.append(
                [
                    "".join(words[i : i + per]) if n == 1 else " ".join(words[i : i + per])
                    for i in range(0, len(words), per)
                ]
            )
    else:
        layouts = [text]
    best, best_scale = None, -1.0
    for lines in layouts:
        t = _text_image(lines, fill)
        if rotate:
            t = t.rotate(rotate, expand=True)
        scale = min(bw / t.width, bh / t.height)
        if scale > best_scale:
            best, best_scale = t, scale
    assert best is not None
    w, h = max(1, int(best.width * best_scale)), max(1, int(best.height * best_scale))
    t = best.resize((w, h), Image.Resampling.LANCZOS)
    img.paste(t, (x0 + (bw - w) // 2, y0 + (bh - h) // 2), t)


def _barcode(img: Image.Image, box: tuple[int, int, int, int], rng: np.random.Generator) -> None:
    """A white patch with black bars of object-specific widths and a digit line under them."""
    d = ImageDraw.Draw(img)
    x0, y0, x1, y1 = box
    d.rectangle(box, fill=WHITE)
    pad = max(1, (x1 - x0) // 12)
    bars_bottom = y0 + int(0.75 * (y1 - y0))
    x = x0 + pad
    black = True
    while x < x1 - pad:
        w = int(rng.integers(1, 4)) * max(1, (x1 - x0) // 60)
        if black:
            d.rectangle((x, y0 + pad, min(x + w, x1 - pad) - 1, bars_bottom), fill=BLACK)
        x += w
        black = not black
    digits = "".join(str(int(v)) for v in rng.integers(0, 10, 12))
    _paste_text(img, [digits], (x0 + pad, bars_bottom + 1, x1 - pad, y1 - 1), BLACK)


def _nutrition(img: Image.Image, box: tuple[int, int, int, int], ink: RGB, rng: np.random.Generator) -> None:
    """A 'Nutrition Facts'-like block: white panel, a heading and ruled lines of varying length."""
    d = ImageDraw.Draw(img)
    x0, y0, x1, y1 = box
    d.rectangle(box, fill=WHITE, outline=BLACK, width=max(1, (x1 - x0) // 80))
    hh = (y1 - y0) // 6
    _paste_text(img, ["Nutrition Facts"], (x0 + 4, y0 + 3, x1 - 4, y0 + hh), BLACK)
    n = 9
    for i in range(n):
        y = y0 + hh + 4 + i * (y1 - y0 - hh - 8) // n
        frac = 0.4 + 0.55 * float(rng.random())
        lw = max(1, (y1 - y0) // 60) * (3 if i in (0, 4) else 1)
        d.rectangle((x0 + 6, y, x0 + 6 + int((x1 - x0 - 12) * frac), y + lw), fill=BLACK)


def _logo(img: Image.Image, cx: int, cy: int, r: int, pal: tuple[RGB, RGB, RGB, RGB]) -> None:
    """A brand-like blob: an ellipse with an off-centre swoosh and a small star-ish triangle."""
    base, sec, acc, ink = pal
    d = ImageDraw.Draw(img)
    d.ellipse(
        (cx - r, cy - int(0.7 * r), cx + r, cy + int(0.7 * r)), fill=sec, outline=ink, width=max(1, r // 10)
    )
    d.pieslice((cx - r // 2, cy - r // 2, cx + int(1.1 * r), cy + r // 2), 200, 330, fill=acc)
    d.polygon(
        [(cx - int(0.8 * r), cy + r // 6), (cx - r // 3, cy - r // 2), (cx - r // 6, cy + r // 4)], fill=base
    )


def _front_panel(
    img: Image.Image, box: tuple[int, int, int, int], obj: HopeObject, pal: tuple[RGB, RGB, RGB, RGB]
) -> None:
    """The front label: a thick top band with the name, a logo (upper left), product circles (lower right),
    a diagonal accent stripe and a thin bottom band."""
    base, sec, acc, ink = pal
    d = ImageDraw.Draw(img)
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    d.rectangle(box, fill=base)
    d.polygon(
        [
            (x0, y0 + int(0.62 * h)),
            (x0 + int(0.45 * w), y0 + int(0.5 * h)),
            (x0 + int(0.45 * w), y0 + int(0.56 * h)),
            (x0, y0 + int(0.70 * h)),
        ],
        fill=acc,
    )
    band = int(0.34 * h)
    d.rectangle((x0, y0, x1, y0 + band), fill=sec)
    d.rectangle((x0, y0 + band, x1, y0 + band + max(2, h // 60)), fill=acc)
    r = max(4, int(0.12 * min(w, h)))
    lx = x0 + int(0.02 * w) + r
    _paste_text(
        img,
        obj.name,
        (lx + r + int(0.03 * w), y0 + int(0.03 * h), x1 - int(0.03 * w), y0 + band - int(0.03 * h)),
        _shade(base, 0.8) if sum(sec) > 600 else ink,
    )
    _logo(img, lx, y0 + band // 2, r, pal)
    k = 3 + obj.obj_id % 3
    for i in range(k):
        rr = max(3, int(min(w, h) * (0.16 - 0.02 * i)))
        cx = x0 + int(w * (0.62 + 0.12 * (i % 2) + 0.05 * i))
        cy = y0 + int(h * (0.55 + 0.09 * i))
        cx, cy = min(cx, x1 - rr), min(cy, y1 - rr - h // 14)
        d.ellipse(
            (cx - rr, cy - rr, cx + rr, cy + rr),
            fill=acc if i % 2 == 0 else sec,
            outline=_shade(acc, 0.6),
            width=max(1, rr // 8),
        )
    d.rectangle((x0, y1 - max(2, h // 14), x1, y1), fill=sec)
    _paste_text(
        img,
        [f"NET WT {obj.obj_id * 37 % 500 + 100} g"],
        (x0 + int(0.04 * w), y1 - max(2, h // 14), x0 + int(0.5 * w), y1),
        _shade(base, 0.7),
    )


def _back_panel(
    img: Image.Image,
    box: tuple[int, int, int, int],
    obj: HopeObject,
    pal: tuple[RGB, RGB, RGB, RGB],
    rng: np.random.Generator,
) -> None:
    """The back: light background, small name at the top left, nutrition block left, barcode lower right."""
    base, sec, acc, ink = pal
    d = ImageDraw.Draw(img)
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    d.rectangle(box, fill=_shade(sec, 1.3))
    d.rectangle((x0, y0, x1, y0 + int(0.12 * h)), fill=base)
    _paste_text(
        img,
        obj.name,
        (x0 + int(0.03 * w), y0 + 2, x0 + int(0.6 * w), y0 + int(0.12 * h) - 2),
        ink,
        max_lines=1,
    )
    _nutrition(
        img, (x0 + int(0.05 * w), y0 + int(0.18 * h), x0 + int(0.52 * w), y0 + int(0.92 * h)), ink, rng
    )
    bw, bh = int(0.36 * w), int(0.22 * h)
    _barcode(
        img, (x1 - bw - int(0.04 * w), y1 - bh - int(0.05 * h), x1 - int(0.04 * w), y1 - int(0.05 * h)), rng
    )
    d.ellipse(
        (x1 - int(0.3 * w), y0 + int(0.2 * h), x1 - int(0.1 * w), y0 + int(0.2 * h) + int(0.2 * w)),
        outline=acc,
        width=max(2, w // 40),
    )


def _panel_size(width_m: float, height_m: float) -> tuple[int, int]:
    """Drawing size (px) of a surface patch of the given physical size, at most 1024 px on a side."""
    s = min(_PX_PER_M, 1024.0 / max(width_m, height_m))
    return max(16, int(round(width_m * s))), max(16, int(round(height_m * s)))


def _side_panel(img: Image.Image, face: str, top: int, obj: HopeObject, pal: tuple[RGB, RGB, RGB, RGB],
                rng: np.random.Generator) -> None:
    """Draw face ``+x``, ``-x``, ``+z`` or ``-z`` of a box or carton below row ``top``."""
    base, sec, acc, ink = pal
    W, H = img.size
    d = ImageDraw.Draw(img)
    if face == "+x":
        d.rectangle((0, top, W, top + (H - top) // 5), fill=sec)
        _paste_text(
            img,
            obj.name,
            (int(0.1 * W), top + (H - top) // 5 + 4, int(0.9 * W), H - 4),
            ink,
            rotate=90,
            max_lines=1,
        )
        r = max(3, W // 5)
        d.ellipse(
            (W // 2 - r, top + (H - top) // 10 - r // 2, W // 2 + r, top + (H - top) // 10 + r // 2),
            fill=acc,
        )
    elif face == "-x":
        d.rectangle((0, top, W, H), fill=_shade(sec, 1.2))
        for i in range(4):
            y = top + int((H - top) * (0.15 + 0.2 * i))
            d.rectangle((0, y, W, y + max(2, (H - top) // (25 + 10 * i))), fill=acc if i % 2 else base)
        _paste_text(
            img,
            ["Best", "before", f"{(obj.obj_id * 7) % 28 + 1:02d}/26"],
            (int(0.15 * W), top + int(0.72 * (H - top)), int(0.85 * W), H - 4),
            BLACK,
        )
    elif face == "+z":
        d.rectangle((0, 0, W, H // 3), fill=sec)
        _paste_text(img, obj.name, (4, H // 3 + 2, int(0.8 * W), H - 2), ink, max_lines=1)
        d.polygon(
            [(int(0.85 * W), int(0.2 * H)), (int(0.95 * W), int(0.5 * H)), (int(0.9 * W), int(0.5 * H))],
            fill=acc,
        )
    else:  # bottom
        d.rectangle((0, 0, W, H), fill=_shade(sec, 1.1))
        _paste_text(
            img,
            [f"LOT {obj.obj_id:02d}{int(rng.integers(1000, 9999))}"],
            (int(0.05 * W), int(0.2 * H), int(0.6 * W), int(0.8 * H)),
            BLACK,
        )
        d.rectangle((int(0.7 * W), int(0.25 * H), int(0.92 * W), int(0.75 * H)), outline=acc, width=2)


def _gable(img: Image.Image, face: str, top: int, obj: HopeObject, pal: tuple[RGB, RGB, RGB, RGB]) -> None:
    """A carton's gable above row ``top``: coloured roof, the name on front and back, a spout ring on the front."""
    base, sec, acc, ink = pal
    W, H = img.size
    d = ImageDraw.Draw(img)
    d.rectangle((0, 0, W, top), fill=sec)
    d.rectangle((0, top - max(2, top // 8), W, top), fill=acc)
    if face in ("-y", "+y"):
        _paste_text(
            img,
            obj.name,
            (int(0.05 * W), int(0.2 * top), int(0.6 * W), int(0.8 * top)),
            base,
            max_lines=1,
        )
    if face == "-y":
        r = max(3, top // 4)
        d.ellipse(
            (int(0.78 * W) - r, top // 2 - r, int(0.78 * W) + r, top // 2 + r),
            fill=WHITE,
            outline=acc,
            width=max(1, r // 4),
        )


def _box_faces(
    obj: HopeObject, pal: tuple[RGB, RGB, RGB, RGB], rng: np.random.Generator
) -> dict[str, Image.Image]:
    """Face images (at physical aspect) of a box or carton, keyed like ``BOX_CELLS``."""
    base, sec, acc, ink = pal
    X, Y, Z = obj.size
    faces: dict[str, Image.Image] = {}
    roof_frac = 0.0
    if obj.kind == "carton":
        zb, _, zt, _ = carton_levels(obj.size)
        roof_frac = (zt - zb) / Z  # fraction of the face height above the vertical walls
    for face, (wm, hm) in {
        "-y": (X, Z),
        "+y": (X, Z),
        "+x": (Y, Z),
        "-x": (Y, Z),
        "+z": (X, Y),
        "-z": (X, Y),
    }.items():
        W, H = _panel_size(wm, hm)
        img = Image.new("RGB", (W, H), base)
        top = int(round(roof_frac * H))
        if face == "-y":
            _front_panel(img, (0, top, W, H), obj, pal)
        elif face == "+y":
            _back_panel(img, (0, top, W, H), obj, pal, rng)
        else:
            _side_panel(img, face, top, obj, pal, rng)
        if top > 0:  # carton gable: coloured roof with a spout ring on the front
            _gable(img, face, top, obj, pal)
        faces[face] = img
    return faces


def _rev_band(obj: HopeObject, pal: tuple[RGB, RGB, RGB, RGB], rng: np.random.Generator) -> Image.Image:
    """The side band of a solid of revolution (left edge u = 0, seam at -x; top row = top of the object)."""
    base, sec, acc, ink = pal
    lay = side_layout(obj)
    W, H = _panel_size(lay.circumference, lay.length)
    img = Image.new("RGB", (W, H), base)
    d = ImageDraw.Draw(img)

    def rows(lo: float, hi: float) -> tuple[int, int]:
        return int(round((1.0 - hi) * H)), int(round((1.0 - lo) * H))

    label_parts = {"body", "wall"}
    cap_colour = {"bottle": sec if obj.name != "Mayo" else WHITE, "shaker": _shade(base, 0.75)}.get(
        obj.kind, sec
    )
    lab_lo = min(lo for p, lo, _ in lay.parts if p in label_parts)
    lab_hi = max(hi for p, _, hi in lay.parts if p in label_parts)
    for part, lo, hi in lay.parts:
        r0, r1 = rows(lo, hi)
        if part == "rim":
            d.rectangle((0, r0, W, r1), fill=METAL)
        elif part == "cap":
            d.rectangle((0, r0, W, r1), fill=cap_colour)
            for i in range(0, W, max(3, W // 90)):  # grip ridges, with one notch for orientation
                d.line((i, r0, i, r1), fill=_shade(cap_colour, 0.8), width=1)
            d.rectangle((int(0.3 * W), r0, int(0.34 * W), r1), fill=_shade(cap_colour, 0.5))
        elif part == "neck":
            d.rectangle((0, r0, W, r1), fill=_shade(base, 0.85))
        elif part in ("shoulder", "lip"):
            d.rectangle((0, r0, W, r1), fill=base if part == "shoulder" else sec)
    r0, r1 = rows(lab_lo, lab_hi)
    if obj.kind == "bottle":  # the printed label covers the middle of the body only
        r0, r1 = r0 + int(0.08 * (r1 - r0)), r1 - int(0.12 * (r1 - r0))
    if obj.kind == "shaker":
        r0 = r0 + int(0.05 * (r1 - r0))
    hgt = r1 - r0
    _front_panel(img, (0, r0, W // 2, r1), obj, pal)
    _nutrition(img, (W // 2 + W // 60, r0 + int(0.08 * hgt), int(0.74 * W), r1 - int(0.08 * hgt)), ink, rng)
    d.rectangle((int(0.74 * W), r0, W, r1), fill=_shade(sec, 1.2))
    _barcode(img, (int(0.77 * W), r0 + int(0.45 * hgt), int(0.97 * W), r1 - int(0.1 * hgt)), rng)
    _paste_text(
        img, obj.name, (int(0.76 * W), r0 + int(0.06 * hgt), int(0.98 * W), r0 + int(0.35 * hgt)), base
    )
    d.rectangle((0, r0, W, r0 + max(2, hgt // 40)), fill=acc)
    d.rectangle((0, r1 - max(2, hgt // 25), W, r1), fill=acc)
    return img


def _can_cap(img: Image.Image, which: str, obj: HopeObject, rng: np.random.Generator) -> None:
    """A can's metal lid (rings; a pull tab and rivet on top, a printed code below) on the square ``img``."""
    S = img.size[0]
    c = S // 2
    d = ImageDraw.Draw(img)
    for i, f in enumerate((0.98, 0.9, 0.78, 0.55)):
        r = int(f * c)
        d.ellipse(
            (c - r, c - r, c + r, c + r),
            fill=METAL if i % 2 == 0 else _shade(METAL, 1.15),
            outline=METAL_DARK,
            width=max(1, S // 120),
        )
    if which == "top":  # pull tab towards -y (the front), a rivet at the centre
        d.rounded_rectangle(
            (c - S // 10, c, c + S // 10, c + int(0.38 * S)), radius=S // 20, fill=METAL_DARK
        )
        d.ellipse((c - S // 40, c - S // 40, c + S // 40, c + S // 40), fill=_shade(METAL, 0.6))
    else:
        _paste_text(
            img,
            [f"{obj.obj_id:02d}{int(rng.integers(100, 999))}", "BEST BY"],
            (c - int(0.35 * S), c - int(0.2 * S), c + int(0.35 * S), c + int(0.2 * S)),
            METAL_DARK,
        )


def _rev_cap(
    obj: HopeObject, which: str, pal: tuple[RGB, RGB, RGB, RGB], rng: np.random.Generator
) -> Image.Image:
    """A cap disk image (square; the disk inscribed). Top seen from above (x right, y up), bottom from below
    (-x right, y up)."""
    base, sec, acc, ink = pal
    D = obj.size[0]
    S = _panel_size(D, D)[0]
    c = S // 2
    img = Image.new("RGB", (S, S), METAL)
    d = ImageDraw.Draw(img)
    if obj.kind in ("can", "short_can"):
        _can_cap(img, which, obj, rng)
    elif obj.kind == "bottle":
        col = sec if which == "top" else _shade(base, 0.8)
        d.ellipse((0, 0, S - 1, S - 1), fill=col)
        if which == "top":  # flip-top lid with its hinge and a thumb notch
            d.ellipse(
                (int(0.2 * S), int(0.2 * S), int(0.8 * S), int(0.8 * S)), outline=_shade(col, 0.7), width=3
            )
            d.rectangle((int(0.4 * S), int(0.05 * S), int(0.6 * S), int(0.15 * S)), fill=_shade(col, 0.6))
            d.ellipse((int(0.45 * S), int(0.7 * S), int(0.55 * S), int(0.8 * S)), fill=acc)
        else:
            d.polygon(
                [(c, int(0.3 * S)), (int(0.7 * S), int(0.65 * S)), (int(0.3 * S), int(0.65 * S))],
                outline=ink,
                width=3,
            )
    elif obj.kind == "shaker":
        col = _shade(base, 0.75) if which == "top" else base
        d.ellipse((0, 0, S - 1, S - 1), fill=col)
        if which == "top":  # half the lid flips open (sprinkle holes), the other half is the spoon side
            d.pieslice((int(0.08 * S), int(0.08 * S), int(0.92 * S), int(0.92 * S)), 180, 360, fill=sec)
            for k in range(5):
                x = int(S * (0.3 + 0.1 * k))
                d.ellipse(
                    (x - S // 40, int(0.68 * S) - S // 40, x + S // 40, int(0.68 * S) + S // 40), fill=BLACK
                )
            _paste_text(img, ["SHAKE"], (int(0.25 * S), int(0.2 * S), int(0.75 * S), int(0.42 * S)), base)
        else:
            _paste_text(
                img,
                [f"{obj.obj_id:02d}{int(rng.integers(100, 999))}"],
                (int(0.3 * S), int(0.4 * S), int(0.7 * S), int(0.6 * S)),
                ink,
            )
    else:  # cup: printed foil lid on top, plain bottom
        if which == "top":
            d.ellipse((0, 0, S - 1, S - 1), fill=sec)
            d.ellipse((int(0.06 * S), int(0.06 * S), int(0.94 * S), int(0.94 * S)), fill=WHITE)
            _paste_text(img, obj.name, (int(0.18 * S), int(0.3 * S), int(0.82 * S), int(0.6 * S)), acc)
            d.pieslice((int(0.06 * S), int(0.06 * S), int(0.94 * S), int(0.94 * S)), 300, 330, fill=acc)
            d.ellipse((int(0.4 * S), int(0.65 * S), int(0.6 * S), int(0.8 * S)), fill=sec)
        else:
            d.ellipse((0, 0, S - 1, S - 1), fill=_shade(base, 0.9))
            _paste_text(
                img,
                [f"{obj.obj_id:02d}{int(rng.integers(100, 999))}"],
                (int(0.3 * S), int(0.4 * S), int(0.7 * S), int(0.6 * S)),
                ink,
            )
    return img


def make_texture(obj: HopeObject, tex_size: int = TEX_SIZE) -> np.ndarray:
    """The label texture of ``obj`` as (tex_size, tex_size, 3) uint8, row 0 at the top (v = 1)."""
    pal = PALETTES[obj.name]
    rng = np.random.default_rng(1000 + obj.obj_id)
    atlas = Image.new("RGB", (tex_size, tex_size), pal[0])
    if obj.kind in ("box", "carton"):
        regions = {BOX_CELLS[k]: im for k, im in _box_faces(obj, pal, rng).items()}
    else:
        regions = {
            REV_CELLS["side"]: _rev_band(obj, pal, rng),
            REV_CELLS["top"]: _rev_cap(obj, "top", pal, rng),
            REV_CELLS["bottom"]: _rev_cap(obj, "bottom", pal, rng),
        }
    for cell, im in regions.items():
        c0, r0, c1, r1 = cell_pixels(cell, tex_size)
        atlas.paste(im.resize((c1 - c0, r1 - r0), Image.Resampling.LANCZOS), (c0, r0))
    return np.asarray(atlas, dtype=np.uint8).copy()
