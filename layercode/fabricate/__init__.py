"""Fabrication outputs: PrusaSlicer 3MF with a layer-height profile, two-colour 3MF."""
