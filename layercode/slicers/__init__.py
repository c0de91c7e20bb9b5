"""Running real slicers from Python: ``curaengine.slice_mesh`` (CuraEngine CLI)."""

from layercode.slicers.curaengine import SliceResult, derived_settings, slice_mesh

__all__ = ["SliceResult", "derived_settings", "slice_mesh"]
