"""LayerCode for Cura: embeds an optical barcode in the printing layers when G-code is saved.

The standard-library parts of the ``layercode`` package are carried in ``vendor/`` (copied there
by cura_plugin/build_package.py); a source checkout finds them in the repository instead.
"""

import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
for _path in (os.path.join(_HERE, "vendor"), os.path.dirname(os.path.dirname(_HERE))):
    if os.path.isdir(os.path.join(_path, "layercode")):
        if _path not in sys.path:
            sys.path.insert(0, _path)
        break


def getMetaData():
    return {}


def register(app):
    from UM.Resources import Resources

    from .LayerCodePlugin import LayerCodePlugin

    Resources.addSearchPath(_HERE)  # lets the Post Processing menu find scripts/EmbedLayerCode.py
    return {"extension": LayerCodePlugin()}
