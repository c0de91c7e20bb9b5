"""Parametric CadQuery model of the Ember two-tray build plate (LayerCode hardware).

Modules: params (parameters and validation), plate (operations and solid), trays,
assembly (plate + trays + hub envelope), checks (geometry analyses), bending (load
estimate), exports (STEP/STL/DXF), drawing (SVG with setup sheet), build (CLI).
Build everything with ``python -m hardware_cad.build --out build/cad``.
"""
