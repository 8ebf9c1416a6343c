"""Why ``fast`` is what it is: the variants it was chosen over, on every clip of
../shared/clips (``python -m benchmarks.fast_variants``; not part of ``make bench``: it
encodes each clip once per variant).

Each variant is ``fast`` with the settings of its row of :data:`VARIANTS` replaced; every
clip is encoded as ``benchmarks.presets`` encodes a preset (the first ``--clip-frames``
frames, conformed to CIF 12.5 Hz). ``fast`` itself and ``precise``, whose face box a
variant is set against, are ``make bench``'s (``benchmarks/results/presets.json``).
Writes ``benchmarks/results/fast_variants.json``; ``make docs-figures`` renders it
(docs/ANALYSIS.md, "Presets").
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
from collections.abc import Iterator
from pathlib import Path

from benchmarks.presets import CLIP_FRAMES, RESULTS, clip_figures, conform_to, default_clips
from fapcodec.analysis import presets
from fapcodec.model import HeadModel, load_model

# what each variant replaces in fast
VARIANTS: dict[str, dict[str, object]] = {
    "the finest level alone": {"max_levels": 1, "landmark_pose": False},
    "two levels: the global stage, then all parameters at half size": {"landmark_pose": False},
}


@contextlib.contextmanager
def fast_replaced(changes: dict[str, object]) -> Iterator[None]:
    """While open, the ``fast`` preset with ``changes`` on top: the encoder reads its
    preset's row of PRESETS, so a variant encodes as the preset would."""
    kept = presets.PRESETS["fast"]
    presets.PRESETS["fast"] = {**kept, **changes}
    try:
        yield
    finally:
        presets.PRESETS["fast"] = kept


def variant_results(model: HeadModel, clips: list[Path], clip_frames: int, progress=print) -> dict:
    """Every variant's clip figures (``benchmarks.presets.clip_figures``)."""
    variants = {name: {"changes": changes, "clips": {}} for name, changes in VARIANTS.items()}
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            conformed = conform_to(clip, clip_frames, Path(tmp))
            for name, changes in VARIANTS.items():
                progress(f"fast variants: {name} on {clip.name}")
                with fast_replaced(changes):
                    variants[name]["clips"][clip.stem] = clip_figures(model, conformed, "fast")
    return {"clip_frames": clip_frames, "variants": variants}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fast_variants", description=__doc__)
    parser.add_argument("--clip-frames", type=int, default=CLIP_FRAMES)
    parser.add_argument("--clips", type=Path, nargs="*", help="[every clip of ../shared/clips]")
    parser.add_argument("--results", type=Path, default=RESULTS, help="[benchmarks/results]")
    args = parser.parse_args(argv)
    clips = default_clips() if args.clips is None else args.clips
    if not clips:
        raise SystemExit("fast_variants: no clips (../shared/clips is missing; give --clips)")
    results = variant_results(load_model(), clips, args.clip_frames)
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / "fast_variants.json").write_text(json.dumps(results, indent=2) + "\n")
    for name, variant in results["variants"].items():
        cells = ", ".join(
            f"{clip} {c['facial_psnr_db']:.2f} dB" for clip, c in variant["clips"].items()
        )
        print(f"{name}: {cells}")


if __name__ == "__main__":
    main()
