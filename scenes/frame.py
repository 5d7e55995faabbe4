"""The frame both renderers return: linear float RGBA, named layers, metadata.

Row 0 is the top row in every array and file. Images stay linear; the sRGB
encoding (`srgb_encode`) happens once, when a preview or a report is written,
identically for both renderers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import write_file


# Channel names of a layer in the EXR file, by its number of channels.
_SUFFIXES = {1: ("Y",), 2: ("X", "Y"), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}
_VECTOR_LAYERS = {"normal": ("X", "Y", "Z")}


@dataclass
class Frame:
    """A rendered image.

    rgba : (H, W, 4) float32, linear; A is coverage.
    layers : name → (H, W) or (H, W, C) float32 (e.g. ``diffuse``, ``depth``, ``variance``).
    metadata : renderer, times, samples … (JSON-serializable).
    """

    rgba: np.ndarray
    layers: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self.rgba = np.ascontiguousarray(self.rgba, dtype=np.float32)
        if self.rgba.ndim != 3 or self.rgba.shape[2] != 4:
            raise ValueError(f"Frame.rgba must be (H, W, 4), got {self.rgba.shape}")
        for name, layer in self.layers.items():
            layer = np.ascontiguousarray(layer, dtype=np.float32)
            if layer.shape[:2] != self.rgba.shape[:2]:
                raise ValueError(f"layer {name!r} is {layer.shape[:2]}, the frame {self.rgba.shape[:2]}")
            self.layers[name] = layer

    @property
    def rgb(self) -> np.ndarray:
        return self.rgba[..., :3]

    @property
    def alpha(self) -> np.ndarray:
        return self.rgba[..., 3]

    @property
    def height(self) -> int:
        return self.rgba.shape[0]

    @property
    def width(self) -> int:
        return self.rgba.shape[1]

    def finite(self) -> bool:
        return bool(np.isfinite(self.rgba).all() and all(np.isfinite(v).all() for v in self.layers.values()))

    # -- files ---------------------------------------------------------------

    def write_exr(self, path: str | Path) -> Path:
        """Linear float OpenEXR: R G B A, then each layer as ``name.R`` … The
        metadata goes into the header as JSON. Written atomically."""
        import OpenEXR

        # OpenEXR reads the raw buffer: every channel must be contiguous.
        channels = {c: np.ascontiguousarray(self.rgba[..., i]) for i, c in enumerate("RGBA")}
        for name, layer in self.layers.items():
            data = layer[..., None] if layer.ndim == 2 else layer
            suffixes = _VECTOR_LAYERS.get(name) if data.shape[2] == 3 else None
            suffixes = suffixes or _SUFFIXES.get(data.shape[2]) or tuple(str(i) for i in range(data.shape[2]))
            for i, s in enumerate(suffixes):
                channels[f"{name}.{s}"] = np.ascontiguousarray(data[..., i])
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
                  "lightgap": json.dumps(self.metadata, default=str)}
        return write_file(path, lambda tmp: OpenEXR.File(header, channels).write(str(tmp)))

    def write_png(self, path: str | Path, *, exposure: float = 0.0) -> Path:
        """The sRGB preview (8 bit, alpha kept)."""
        from PIL import Image

        rgb8 = srgb_encode(self.rgb * 2.0 ** exposure)
        a8 = np.round(np.clip(self.alpha, 0, 1) * 255).astype(np.uint8)
        img = Image.fromarray(np.dstack([rgb8, a8]), "RGBA")
        return write_file(path, lambda tmp: img.save(tmp, format="PNG"))

    def write(self, path: str | Path) -> tuple[Path, Path]:
        """OUT.exr and OUT.png beside it."""
        path = Path(path)
        exr = self.write_exr(path.with_suffix(".exr"))
        return exr, self.write_png(path.with_suffix(".png"))

    @classmethod
    def read_exr(cls, path: str | Path) -> "Frame":
        import OpenEXR

        with OpenEXR.File(str(path), separate_channels=True) as f:
            header = dict(f.header())
            chans = {name: np.array(ch.pixels, dtype=np.float32) for name, ch in f.channels().items()}
        rgba = np.dstack([chans.pop(c) for c in "RGBA"])
        groups: dict[str, list[tuple[str, np.ndarray]]] = {}
        for name, px in chans.items():
            layer, _, suffix = name.rpartition(".")
            groups.setdefault(layer, []).append((suffix, px))
        layers = {}
        for layer, parts in groups.items():
            n = len(parts)
            order = _VECTOR_LAYERS.get(layer) if n == 3 else None
            order = order or _SUFFIXES.get(n) or tuple(str(i) for i in range(n))
            by = dict(parts)
            if set(by) != set(order):
                order = sorted(by)
            layers[layer] = by[order[0]] if n == 1 else np.dstack([by[s] for s in order])
        meta = header.get("lightgap")
        return cls(rgba, layers, json.loads(meta) if isinstance(meta, str) else {})


def srgb_curve(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] → the sRGB-encoded value in [0, 1] (IEC 61966-2-1, colour's
    `eotf_inverse_sRGB`), float64. Clips to [0, 1] and maps NaN to 0 first."""
    from colour.models import eotf_inverse_sRGB  # imported here: ~1 s, paid only when a preview is written

    x = np.clip(np.nan_to_num(np.asarray(linear, np.float64), nan=0.0), 0.0, 1.0)
    return eotf_inverse_sRGB(x)


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear RGB → 8-bit sRGB, clipped to [0, 1] first. The one display transform of
    the project: previews and reports use nothing else (the report's viewer.js applies
    the same curve in the browser, tested against this one)."""
    return np.round(srgb_curve(linear) * 255.0).astype(np.uint8)


def srgb_decode(srgb8: np.ndarray) -> np.ndarray:
    """8-bit sRGB → linear float (colour's `eotf_sRGB`)."""
    from colour.models import eotf_sRGB

    return eotf_sRGB(np.asarray(srgb8, np.float64) / 255.0).astype(np.float32)
