"""Post Processing script "Embed LayerCode": a LayerCode tag from the one slice Cura gives a script.

A post-processing script only gets the G-code of one slice, so the coarse (white) coding layers
are built from the fine slice by the G-code engine's ``merge`` (k fine layers become one layer
k times as high, with their extrusion summed). The full LayerCode plugin's "Embed LayerCode"
setting slices the model a second time at h1 instead, which gives the coarse layers CuraEngine's
own toolpaths; use one or the other, not both.

h0 is the slice's layer height and the first layer height is read from the G-code.
"""

import importlib.util
import os
import sys

from ..Script import Script

_SCRIPT_DIR = os.path.dirname(os.path.abspath(__file__))
_MODULE = "layercode_cura_tagging"


def _tagging():
    """The plugin's tagging module (it also puts the vendored layercode package on sys.path)."""
    if _MODULE in sys.modules:
        return sys.modules[_MODULE]
    candidates = [os.path.dirname(_SCRIPT_DIR),  # installed: LayerCode/scripts/ beside LayerCode/tagging.py
                  os.path.join(os.path.dirname(_SCRIPT_DIR), "LayerCode")]  # source tree: cura_plugin/
    try:
        from UM.PluginRegistry import PluginRegistry

        registry = PluginRegistry.getInstance()
        path = registry.getPluginPath("LayerCode") if registry is not None else None
        if isinstance(path, str):
            candidates.append(path)
    except Exception:
        pass
    for folder in candidates:
        if os.path.isfile(os.path.join(folder, "tagging.py")):
            for vendor in (os.path.join(folder, "vendor"), os.path.dirname(os.path.dirname(folder))):
                if os.path.isdir(os.path.join(vendor, "layercode")):
                    if vendor not in sys.path:
                        sys.path.insert(0, vendor)
                    break
            spec = importlib.util.spec_from_file_location(_MODULE, os.path.join(folder, "tagging.py"))
            module = importlib.util.module_from_spec(spec)
            sys.modules[_MODULE] = module  # dataclasses look their module up there
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[_MODULE]
                raise
            return module
    raise ImportError("the LayerCode plugin files (tagging.py, vendor/layercode) were not found; "
                      "install the LayerCode plugin package")


SETTINGS = """{
    "name": "Embed LayerCode",
    "key": "EmbedLayerCode",
    "metadata": {},
    "version": 2,
    "settings": {
        "layercode_id": {"label": "Tag ID", "description": "The integer carried by the tag.",
            "type": "int", "default_value": 1234, "minimum_value": "0"},
        "layercode_bits": {"label": "ID bits", "description": "Number of bits of the ID.",
            "type": "int", "default_value": 24, "minimum_value": "1"},
        "layercode_check": {"label": "Check bits", "description": "CRC over the ID (none = ID bits only).",
            "type": "enum", "options": {"none": "None", "crc4": "CRC-4", "crc8": "CRC-8", "crc16": "CRC-16"},
            "default_value": "crc8"},
        "layercode_ecc": {"label": "Reed-Solomon symbols", "description": "Parity symbols of 4 bits; 2 correct one symbol. Even.",
            "type": "int", "default_value": 0, "minimum_value": "0"},
        "layercode_k": {"label": "Coarse multiple k", "description": "White coding layers are printed at h1 = k times the layer height.",
            "type": "int", "default_value": 3, "minimum_value": "2"},
        "layercode_M": {"label": "Bit-1 ratio M", "description": "A bit 1 is M times as thick as a bit 0.",
            "type": "float", "default_value": 2, "minimum_value": "1.5"},
        "layercode_N": {"label": "Marker ratio N", "description": "Markers are N times the baseline thickness h.",
            "type": "float", "default_value": 4, "minimum_value": "2"},
        "layercode_layout": {"label": "Tag size from", "description": "Number of copies (h as large as fits) or h (as many copies as fit).",
            "type": "enum", "options": {"copies": "Number of copies", "h": "Baseline thickness h"}, "default_value": "copies"},
        "layercode_copies": {"label": "Copies", "description": "Copies of the tag along the part.",
            "type": "int", "default_value": 1, "minimum_value": "1", "enabled": "layercode_layout == 'copies'"},
        "layercode_h": {"label": "Baseline thickness h", "description": "Thickness of a bit 0; a multiple of k times the layer height.",
            "unit": "mm", "type": "float", "default_value": 0.6, "minimum_value": "0.001", "enabled": "layercode_layout == 'h'"},
        "layercode_max_flow": {"label": "Maximum flow", "description": "Slow merged coarse layers down to at most this volumetric flow (0 = no limit).",
            "unit": "mm³/s", "type": "float", "default_value": 0, "minimum_value": "0"}
    }
}"""


class EmbedLayerCode(Script):
    def getSettingDataString(self):
        return SETTINGS

    def execute(self, data):
        try:
            tagging = _tagging()
        except ImportError as error:
            self._tell(str(error))
            return data
        from layercode.errors import LayerCodeError

        try:
            return embed(tagging, data, self.getSettingValueByKey)
        except LayerCodeError as error:
            self._tell(error.message + (". " + error.hint if error.hint else "") + ". The G-code has NO tag.")
        except ImportError as error:
            self._tell(f"the LayerCode G-code engine is missing ({error}); reinstall the plugin. The G-code has NO tag.")
        return data

    @staticmethod
    def _tell(text):
        try:
            from UM.Message import Message

            Message(text, title="Embed LayerCode", lifetime=0).show()
        finally:
            try:
                from UM.Logger import Logger

                Logger.log("e", "Embed LayerCode: %s", text)
            except Exception:
                pass
        EmbedLayerCode.last_message = text


def embed(tagging, data, value):
    """The tagged chunks; ``value(key)`` gives the script's settings."""
    from layercode.errors import LayerCodeError
    from layercode.gcode import merge_chunks, read_layers

    if tagging.is_marked(data):
        return data
    lines = "".join(data).splitlines(keepends=True)
    stream = read_layers(lines)
    layers = [layer for layer in stream.layers() if layer.number >= 0]
    if not layers:
        raise LayerCodeError("the G-code has no layers")
    layer_height = stream.info.layer_height
    if not layer_height:
        if len(layers) < 2:
            raise LayerCodeError("the layer height is not in the G-code header and there is only one layer")
        layer_height = layers[1].z - layers[0].z
    get = {key: value(key) for key in tagging.SETTING_KEYS.values() if key not in
           ("layercode_enabled", "layercode_h0")}
    get.update(layercode_enabled=True, layercode_h0=layer_height)
    tag = tagging.read_tag_settings(get.get)
    plan = tagging.tag_plan(tag, layers[-1].z, layer_height, layers[0].z)
    max_flow = float(value("layercode_max_flow") or 0)
    merged = merge_chunks(list(data), plan, max_flow=max_flow or None)
    return tagging.mark(merged, plan)
