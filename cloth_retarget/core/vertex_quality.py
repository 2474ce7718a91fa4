"""Per-vertex quality of one retargeted frame, and the colours the viewport shows it in.

The live preview (blender/preview.py) puts these on the previewed cloth, so an artist sees where
a frame is bad, not only that it is (the report's measures are means over the cloth):

- **distance**: the signed distance to the target body (negative inside);
- **stretch**: at each vertex, the mean over its edges of ``len / goal - 1``, where ``goal`` is
  the source cloth's edge length at that frame scaled to the target garment (target rest length
  over source rest length): positive where the target's edges are longer than the source's at
  that moment, negative where shorter. It is what the strain passes aim at, so a coloured patch
  is stretch the retarget added, not the source's own;
- **push**: how far collision handling (step 6: push-out, smoothing, edge lengths) moved the
  vertex from where the transferred details put it.

Colours are display (sRGB) ramps, given as linear RGBA for Blender's float colour attributes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import TINY, edge_lengths


@dataclass(frozen=True)
class Measure:
    """One per-vertex measure as the panel offers it: ``scale`` is the default full scale of its
    colour ramp, in ``unit`` ("m", or "%" for stretch)."""

    name: str
    label: str
    description: str
    unit: str
    scale: float
    #: the ramp: (position in units of the scale, sRGB colour), positions increasing
    stops: tuple[tuple[float, tuple[float, float, float]], ...]

    @property
    def setting(self) -> str:
        """The name of the setting that holds its full scale."""
        return f"preview_{self.name.lower()}_scale"

    def scale_in_values(self, scale: float) -> float:
        """The full scale in the measure's own values (stretch is kept as a fraction)."""
        return scale / 100.0 if self.unit == "%" else scale

    def legend(self, scale: float) -> tuple[str, ...]:
        """What the colours mean at full scale ``scale`` (in ``unit``), a short line per colour."""
        amount = f"{scale:g} %" if self.unit == "%" else _length(scale)
        return tuple(line.format(amount) for line in LEGENDS[self.name])


RED, DARK_RED = (1.0, 0.0, 0.0), (0.45, 0.0, 0.0)
YELLOW, GREEN, CYAN, BLUE = (1.0, 0.9, 0.0), (0.1, 0.8, 0.1), (0.0, 0.75, 0.9), (0.1, 0.25, 1.0)
VIOLET, WHITE, ORANGE, MAGENTA = (0.5, 0.2, 0.95), (0.95, 0.95, 0.95), (1.0, 0.45, 0.0), (0.85, 0.1, 0.75)

MEASURES: tuple[Measure, ...] = (
    Measure("DISTANCE", "Distance", "Signed distance of each cloth vertex to the target body (red: inside)",
            "m", 0.03,
            ((-1.0, DARK_RED), (-1e-9, RED), (0.0, YELLOW), (1 / 3, GREEN), (2 / 3, CYAN), (1.0, BLUE))),
    Measure("STRETCH", "Stretch",
            "How much longer (orange) or shorter (violet) each vertex's edges are than the "
            "source cloth's at that frame, scaled to the target garment", "%", 5.0,
            ((-1.0, VIOLET), (0.0, WHITE), (1.0, ORANGE))),
    Measure("PUSH", "Push",
            "How far collision handling (push-out, smoothing, edge lengths) moved each vertex",
            "m", 0.01, ((0.0, WHITE), (1.0, MAGENTA))),
)
MEASURE_NAMES = tuple(measure.name for measure in MEASURES)
LEGENDS = {
    "DISTANCE": ("red: inside the body", "yellow: on the body", "blue: {} away or more"),
    "STRETCH": ("violet: {} shorter than the source", "white: as the source", "orange: {} longer"),
    "PUSH": ("white: not moved", "magenta: pushed {} or more"),
}


def measure(name: str) -> Measure:
    return MEASURES[MEASURE_NAMES.index(name)]


def _length(metres: float) -> str:
    return f"{metres * 1000:g} mm" if metres < 0.01 else f"{metres * 100:g} cm"


def rest_length_scale(source_rest: np.ndarray, target_rest: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Target rest length over source rest length (E,), edge by edge: the garments' size ratio."""
    return edge_lengths(target_rest, edges) / np.maximum(edge_lengths(source_rest, edges), TINY)


def vertex_stretch(cloth: np.ndarray, source_cloth: np.ndarray, edges: np.ndarray,
                   length_scale: np.ndarray) -> np.ndarray:
    """Per vertex (N,), the mean over its edges of ``len / (source len * length_scale) - 1`` for
    the target ``cloth`` (N, 3) against the ``source_cloth`` (N, 3) of the same frame; 0 for a
    vertex without edges."""
    goal = edge_lengths(source_cloth, edges) * length_scale
    strain = edge_lengths(cloth, edges) / np.maximum(goal, TINY) - 1.0
    ends = edges.ravel()  # each edge's two vertices, side by side: each gets the edge's strain
    count = len(cloth)
    sums = np.bincount(ends, weights=np.repeat(strain, 2), minlength=count)
    return sums / np.maximum(np.bincount(ends, minlength=count), 1)


@dataclass(frozen=True)
class VertexQuality:
    """The three measures (N,) of one frame, by measure name in :attr:`values`."""

    distance: np.ndarray
    stretch: np.ndarray
    push: np.ndarray

    @classmethod
    def of(cls, cloth: np.ndarray, signed_distance: np.ndarray, transferred: np.ndarray,
           source_cloth: np.ndarray, edges: np.ndarray, length_scale: np.ndarray) -> VertexQuality:
        """From the retargeted ``cloth`` (N, 3), its signed distances (N,), the ``transferred``
        cloth before collision handling (N, 3) and the source cloth of that frame (N, 3)."""
        return cls(distance=signed_distance, stretch=vertex_stretch(cloth, source_cloth, edges, length_scale),
                   push=np.linalg.norm(cloth - transferred, axis=1))

    @property
    def values(self) -> dict[str, np.ndarray]:
        return {"DISTANCE": self.distance, "STRETCH": self.stretch, "PUSH": self.push}


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """Display (sRGB) values in 0..1 to linear ones, as Blender's float colours hold them."""
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def ramp(name: str, values: np.ndarray, scale: float) -> np.ndarray:
    """sRGB colours (N, 3) of ``values`` (N,) of measure ``name`` with full scale ``scale`` (in
    the measure's own values: a fraction for stretch); beyond the ramp's ends, its end colours."""
    stops = measure(name).stops
    positions = np.array([position for position, _ in stops])
    colours = np.array([colour for _, colour in stops])
    t = np.asarray(values, dtype=np.float64) / max(scale, TINY)
    return np.stack([np.interp(t, positions, colours[:, channel]) for channel in range(3)], axis=1)


def colours(name: str, values: np.ndarray, scale: float) -> np.ndarray:
    """Linear RGBA (N, 4) float32 of :func:`ramp`, for a float colour attribute."""
    rgb = srgb_to_linear(ramp(name, values, scale))
    return np.column_stack([rgb, np.ones(len(rgb))]).astype(np.float32)
