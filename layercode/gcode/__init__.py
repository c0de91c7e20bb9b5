"""G-code engine: read Cura / PrusaSlicer G-code by layer, splice, merge, verify (standard library only).

See docs/gcode.md for the public API. Python 3.8 compatible (the Cura plugin carries it).
"""

from layercode.gcode.merge import merge_chunks, merge_file, merge_lines
from layercode.gcode.reader import GcodeStream, Layer, SliceInfo, lines_of_chunks, open_gcode, read_chunks, read_layers
from layercode.gcode.splice import SpliceReport, select_layers, splice_chunks, splice_files, splice_lines
from layercode.gcode.state import State
from layercode.gcode.verify import VerifyResult, verify_file, verify_lines

__all__ = [
    "GcodeStream", "Layer", "SliceInfo", "SpliceReport", "State", "VerifyResult", "lines_of_chunks",
    "merge_chunks", "merge_file", "merge_lines", "open_gcode", "read_chunks", "read_layers", "select_layers",
    "splice_chunks", "splice_files", "splice_lines", "verify_file", "verify_lines",
]
