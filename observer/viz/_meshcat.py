"""Meshcat import and the scene objects that meshcat 0.3 has no Python class for.

Imported only by the modules that talk to Meshcat, so that the rest of :mod:`observer.viz`
works without the ``viz`` extra.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import MissingDependencyError

#: How to get the ``viz`` extra: from the package index, or from a source checkout.
INSTALL_HINT = 'pip install "catheter-observer[viz]", or pip install ".[viz]" in a source checkout'

try:
    import meshcat
    import meshcat.animation
    import meshcat.geometry as mg
    import meshcat.transformations  # noqa: F401 - used by meshcat.animation
    import umsgpack
except ImportError as error:  # pragma: no cover - exercised by hiding meshcat in a test
    raise MissingDependencyError(
        f"the viewer and HTML export need meshcat (the viz extra): {INSTALL_HINT} "
        f"[{type(error).__name__}: {error}]"
    ) from error

__all__ = [
    "BufferMesh",
    "Sprite",
    "SpriteMaterial",
    "TextTexture",
    "meshcat",
    "mg",
    "pack_array",
    "umsgpack",
]

# msgpack extension codes of typed arrays in meshcat's JavaScript decoder (msgpack-lite).
_EXT_CODES = {
    np.dtype(np.float32): (0x17, "Float32Array"),
    np.dtype(np.uint16): (0x14, "Uint16Array"),
    np.dtype(np.uint32): (0x16, "Uint32Array"),
}


def pack_array(array: np.ndarray, item_size: int) -> dict:
    """Lower a contiguous float32/uint16/uint32 array into a three.js buffer attribute."""
    code, name = _EXT_CODES[array.dtype]
    return {
        "itemSize": item_size,
        "type": name,
        "array": umsgpack.Ext(code, array.tobytes()),
        "normalized": False,
    }


def index_array(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Faces as the smallest index type three.js takes (half the bytes below 65536 vertices)."""
    dtype = np.uint16 if n_vertices < 65536 else np.uint32
    return np.ascontiguousarray(faces, dtype=dtype).ravel()


class BufferMesh(mg.Geometry):
    """Indexed triangle mesh with optional per-vertex colours, lowered as a BufferGeometry.

    Unlike ``meshcat.geometry.TriangularMeshGeometry`` it takes pre-lowered attributes, so that
    a viewer re-sending a deforming mesh packs the constant index and colours only once.
    """

    def __init__(self, position: dict, index: dict, color: dict | None = None) -> None:
        super().__init__()
        self.position, self.index, self.color = position, index, color

    @classmethod
    def from_arrays(
        cls, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None = None
    ) -> BufferMesh:
        """Mesh from vertices (V, 3) [m], faces (F, 3) and optional RGB colours (V, 3)."""
        position = pack_array(np.ascontiguousarray(vertices, dtype=np.float32).ravel(), 3)
        index = pack_array(index_array(faces, len(vertices)), 1)
        color = None
        if colors is not None:
            color = pack_array(np.ascontiguousarray(colors, dtype=np.float32).ravel(), 3)
        return cls(position, index, color)

    def lower(self, object_data: dict) -> dict:
        attributes = {"position": self.position}
        if self.color is not None:
            attributes["color"] = self.color
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {"attributes": attributes, "index": self.index},
        }


class TextTexture(mg.Texture):
    """Texture on which the browser draws one line of black text (meshcat's ``_text`` type).

    The text is rendered in the page by a 2D canvas (256 x 256 pixels, centred, shrunk to fit
    the width), so it needs no font file and no network.
    """

    def __init__(self, text: str, font_size: int = 28, font_face: str = "sans-serif") -> None:
        super().__init__()
        self.text, self.font_size, self.font_face = text, font_size, font_face

    def lower(self, object_data: dict) -> dict:
        return {
            "uuid": self.uuid,
            "type": "_text",
            "text": self.text,
            "font_size": self.font_size,
            "font_face": self.font_face,
        }


class SpriteMaterial(mg.Material):
    """three.js SpriteMaterial showing a texture, drawn on top of the scene."""

    def __init__(self, texture: mg.Texture) -> None:
        super().__init__()
        self.map = texture

    def lower(self, object_data: dict) -> dict:
        return {
            "uuid": self.uuid,
            "type": "SpriteMaterial",
            "color": 0xFFFFFF,
            "map": self.map.lower_in_object(object_data),
            "transparent": True,
            "depthTest": False,
            "sizeAttenuation": True,
        }


class Sprite(mg.Object):
    """A camera-facing square of side ``size`` [m] (three.js Sprite), e.g. a text label."""

    def __init__(self, material: SpriteMaterial, size: float) -> None:
        mg.SceneElement.__init__(self)
        self.material, self.size = material, size

    def lower(self) -> dict:
        data = {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [],
            "materials": [],
            "textures": [],
            "object": {
                "uuid": self.uuid,
                "type": "Sprite",
                "material": self.material.uuid,
                "matrix": np.diag([self.size, self.size, 1.0, 1.0]).ravel(order="F").tolist(),
                "renderOrder": 10,
            },
        }
        self.material.lower_in_object(data)
        return data
