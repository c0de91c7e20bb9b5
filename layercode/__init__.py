"""LayerCode: optical barcodes carried by the printing layers of 3D prints.

Data flows one way: plan -> fabricate -> photo -> decode. The codec, payload, plan and
G-code modules use the standard library only, so the Cura plugin can carry them.
"""

__version__ = "0.1.0"
