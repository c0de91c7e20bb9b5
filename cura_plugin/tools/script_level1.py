"""Run the EmbedLayerCode post-processing script in Cura's real Script machinery, without Cura's GUI.

Cura's PostProcessingPlugin.Script and Uranium's real ContainerRegistry and setting stacks, with a
mocked application (level 1). Run with the Python that has Cura's modules (/usr/bin/python3):

    /usr/bin/python3 cura_plugin/tools/script_level1.py --script DIR/scripts/EmbedLayerCode.py \
        --gcode fine.gcode --out tagged.gcode --set layercode_id=77 --set layercode_k=3

The input G-code is cut into Cura's chunks the way the plugin does; prints a JSON report.
"""

import argparse
import importlib.util
import json
import os
import sys
import time
import types
from unittest.mock import MagicMock, patch

CURA_PLUGINS = "/usr/lib/cura/plugins"


def parse_value(text):
    try:
        return json.loads(text)
    except ValueError:
        return text


def load_script(path):
    """Load the script as Cura's PostProcessingPlugin.loadScripts does (module under the plugin's name)."""
    package = types.ModuleType("PostProcessingPlugin")  # its __init__ would build the Qt plugin object
    package.__path__ = [os.path.join(CURA_PLUGINS, "PostProcessingPlugin")]
    sys.modules.setdefault("PostProcessingPlugin", package)
    name = "PostProcessingPlugin.PostProcessingPlugin." + os.path.splitext(os.path.basename(path))[0]
    inner = types.ModuleType("PostProcessingPlugin.PostProcessingPlugin")
    inner.__path__ = []
    sys.modules.setdefault("PostProcessingPlugin.PostProcessingPlugin", inner)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[os.path.splitext(os.path.basename(path))[0]] = module  # as Cura does
    return module, getattr(module, os.path.splitext(os.path.basename(path))[0])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--script", required=True)
    parser.add_argument("--gcode", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()

    app = MagicMock()
    upgrades = MagicMock()
    upgrades.updateFilesData.return_value = None  # nothing to upgrade: the script's definition is current
    report = {}
    with patch("UM.Application.Application.getInstance", return_value=app), \
            patch("UM.VersionUpgradeManager.VersionUpgradeManager.getInstance", return_value=upgrades):
        from UM.Settings.ContainerRegistry import ContainerRegistry

        import UM.Settings.ContainerStack
        import UM.Settings.InstanceContainer

        registry = ContainerRegistry(app)
        UM.Settings.InstanceContainer.setContainerRegistry(registry)  # as UM.Application does
        UM.Settings.ContainerStack.setContainerRegistry(registry)
        module, script_class = load_script(args.script)
        from PostProcessingPlugin.Script import Script

        script = script_class()
        report["is_script"] = isinstance(script, Script)
        script.initialize()
        for item in args.set:
            key, _, value = item.partition("=")
            script._instance.setProperty(key, "value", parse_value(value))
        report["settings"] = {key: script.getSettingValueByKey(key)
                              for key in script.getSettingData()["settings"]}

        tagging = module._tagging()
        with open(args.gcode, encoding="utf-8") as handle:
            chunks = tagging.gcode_chunks(handle.read())
        start = time.monotonic()
        result = script.execute(list(chunks))
        report["execute_s"] = round(time.monotonic() - start, 3)
        report["chunks_in"] = len(chunks)
        report["chunks_out"] = len(result)
        report["changed"] = result != chunks
        report["message"] = getattr(script_class, "last_message", None)
        report["messages_shown"] = app.showMessageSignal.emit.call_count  # what UM.Message.show() calls
        with open(args.out, "w", encoding="utf-8") as handle:
            handle.write("".join(result))
    print(json.dumps(report, default=str))


if __name__ == "__main__":
    main()
