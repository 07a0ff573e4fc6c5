"""Copy the README's figures from an `lcgp reproduce` output folder into docs/figures, small.

The PNGs and the GIF are re-encoded with one palette of 256 colours (octree, no dithering:
the figures are flat colours, so nothing visible changes) and optimized; the script prints
each file's size before and after.

Run from the repository:  lcgp reproduce --out results && python evaluation/docs_figures.py results
"""

from __future__ import annotations

import argparse
from pathlib import Path

from PIL import Image, ImageSequence

#: The figures the README shows.
README_FIGURES = (
    "snapshots_case2.png",
    "mle_by_case.png",
    "lambda_min_case3.png",
    "tradeoff_case3.png",
    "lcgp_case2.gif",
)
DOCS = Path(__file__).resolve().parent.parent / "docs" / "figures"


def _palette(image: Image.Image) -> Image.Image:
    rgb = image.convert("RGB")
    return rgb.quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


def small_copy(source: Path, target: Path) -> None:
    """``source`` re-encoded with one 256-colour palette into ``target`` (PNG or GIF)."""
    with Image.open(source) as image:
        if source.suffix.lower() != ".gif":
            _palette(image).save(target, optimize=True)
            return
        frames = [frame.convert("RGB") for frame in ImageSequence.Iterator(image)]
        image.seek(0)
        durations = [frame.info.get("duration", 125) for frame in ImageSequence.Iterator(image)]
        palette = _palette(frames[len(frames) // 2])
        coded = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
        coded[0].save(
            target,
            save_all=True,
            append_images=coded[1:],
            optimize=True,
            duration=durations,
            loop=image.info.get("loop", 0),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="an `lcgp reproduce` output folder")
    args = parser.parse_args()
    for name in README_FIGURES:
        source = args.results / "figures" / name
        target = DOCS / name
        small_copy(source, target)
        print(f"{target}: {source.stat().st_size // 1024} KB -> {target.stat().st_size // 1024} KB")


if __name__ == "__main__":
    main()
