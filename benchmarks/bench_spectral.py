"""Cost of the spectral reference against the RGB one at equal noise (issue 14).

    python benchmarks/bench_spectral.py [--scenes NAME ...] [--size 64] [--spp 128] [--repeat 2]

For each scene (a suite scene with spectra, at `--size` pixels across), both references
render the same `--spp` samples a pixel: RGB in this process (llvm_ad_rgb), spectral in
the spectral worker (llvm_ad_spectral, `reference.spectral`). Each side is warmed up once
with the same call (kernels compiled, the worker started, the scene loaded), then the
best of `--repeat` is taken. Printed side by side: the relative standard error ε
(`reference.render`'s, from the samples' second moments), render seconds (the frame's
`render_s`: the passes only), wall seconds of the call (the spectral one's includes
sending the scene and the frame between processes), time per sample; and the ratios
spectral / RGB: per sample, in variance (ε²), and at equal noise — since ε ∝ 1/√N,
the spectral reference needs (ε_s/ε_rgb)² times the samples for the RGB one's noise, so
its cost at equal noise is (t_s/t_rgb)·(ε_s/ε_rgb)².

Spectral costs more per sample (textures evaluated per wavelength) and needs more
samples for the same noise (the four wavelengths of a path are sampled too: colour
noise, large under a lamp of narrow lines such as FL11, whose lines the sensor's
wavelength sampling does not aim at).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DEFAULT_SCENES = ("narrow-band-light", "foley-room")


def run(scene, spectral: bool, spp: int, repeat: int, seed: int) -> dict:
    import reference

    reference.render(scene, spp=spp, seed=seed, spectral=spectral)  # warm-up: kernels, worker, loaded scene
    best = None
    for k in range(repeat):
        t0 = time.perf_counter()
        f = reference.render(scene, spp=spp, seed=seed + 1 + k, spectral=spectral)
        wall = time.perf_counter() - t0
        row = {"spp": int(f.metadata["spp"]), "render_s": float(f.metadata["render_s"]), "wall_s": wall,
               "error": float(f.metadata["relative_error"]), "variant": f.metadata["variant"]}
        if best is None or row["render_s"] < best["render_s"]:
            best = row
    best["per_sample_ms"] = 1e3 * best["render_s"] / best["spp"]
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES))
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--spp", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)

    import scenes
    from reports.check import resized

    print(f"{args.spp} spp, {args.size} px across, best of {args.repeat}; ε = relative standard error")
    print(f"{'scene':<20} {'side':<9} {'variant':<17} {'ε':>8} {'render s':>9} {'wall s':>8} {'ms/spp':>8}")
    for name in args.scenes:
        scene = resized(scenes.load(ROOT / "scenes" / "suite" / f"{name}.toml"), args.size)
        rows = {}
        for side, spectral in (("RGB", False), ("spectral", True)):
            r = rows[side] = run(scene, spectral, args.spp, args.repeat, scene.reference.seed)
            print(f"{name:<20} {side:<9} {r['variant']:<17} {r['error']:>8.4f} {r['render_s']:>9.3f} "
                  f"{r['wall_s']:>8.3f} {r['per_sample_ms']:>8.3f}")
        a, b = rows["RGB"], rows["spectral"]
        per_sample = b["per_sample_ms"] / a["per_sample_ms"]
        variance = (b["error"] / a["error"]) ** 2
        print(f"{name:<20} spectral / RGB: {per_sample:.2f}× per sample, {variance:.2f}× the variance, "
              f"{per_sample * variance:.2f}× the time at equal noise (wall {b['wall_s'] / a['wall_s']:.2f}× at equal spp)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
