"""Drive the real Cura 4.x headless: add a printer, set settings, slice a mesh, save G-code.

Run with the Python that has Cura's modules (Debian: /usr/bin/python3), with a throw-away HOME
holding ~/.config/cura/<ver>/cura.cfg (``[view] opengl_version_detect = force_modern``) and
QT_QPA_PLATFORM=offscreen. Prints one JSON report on stdout. Used by tests/test_cura_plugin.py
and for timing; it is not part of the packaged plugin.

    /usr/bin/python3 cura_plugin/tools/cura_headless.py --mesh part.stl --out part.gcode \
        --machine creality_ender3 --set layer_height=0.1 --set layercode_enabled=True
"""

import argparse
import json
import os
import sys
import time

T0 = time.monotonic()


def parse_args():
    parser = argparse.ArgumentParser()
    parser.add_argument("--mesh", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--machine", default="creality_ender3")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a user setting on the global stack (value parsed as JSON when it can be)")
    parser.add_argument("--timeout", type=float, default=120)
    parser.add_argument("--compare-coarse", action="store_true",
                        help="after saving, slice in Cura at the plugin's h1 and compare with its coarse slice")
    return parser.parse_args()


def parse_value(text):
    for candidate in (text, text.lower()):
        try:
            return json.loads(candidate)
        except ValueError:
            pass
    return text


def toolpath_layers(chunks):
    """{layer number: list of G0/G1 lines} of Cura-layout chunks."""
    layers = {}
    current = None
    for line in "".join(chunks).splitlines():
        if line.startswith(";LAYER:"):
            current = int(line[7:])
            layers[current] = []
        elif current is not None and (line.startswith("G0 ") or line.startswith("G1 ")):
            layers[current].append(line.split(";")[0].strip())
    return layers


def compare_layers(reference, other):
    """How many layers, and how many of their G0/G1 lines, are identical."""
    a, b = toolpath_layers(reference), toolpath_layers(other)
    same_layers = sum(1 for n in a if a[n] == b.get(n))
    lines = sum(len(v) for v in a.values())
    same_lines = sum(sum(1 for x, y in zip(a[n], b.get(n, [])) if x == y) for n in a)
    return {"layers": len(a), "other_layers": len(b), "identical_layers": same_layers,
            "lines": lines, "identical_lines": same_lines}


def main():
    args = parse_args()
    sys.argv = ["/usr/bin/cura", "--headless"]  # argv[0] sets Cura's install prefix
    from PyQt5.QtCore import QTimer, QUrl  # the driver may use Qt; the plugin does not
    from cura.CuraApplication import CuraApplication

    import socket

    import UM.Backend.Backend

    def free_port():
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            return probe.getsockname()[1]

    original_init = UM.Backend.Backend.Backend.__init__

    def backend_init(self, *a, **k):  # Cura's fixed port 49674 clashes when runs follow each other
        original_init(self, *a, **k)
        self._port = free_port()

    UM.Backend.Backend.Backend.__init__ = backend_init
    app = CuraApplication()
    report = {"phases": {}, "errors": []}
    state = {"phase": "machine", "t": time.monotonic()}

    def finish(code):
        report["total_s"] = round(time.monotonic() - T0, 3)
        print(json.dumps(report, default=str), flush=True)
        sys.stdout.flush()
        os._exit(code)

    def mark(name):
        now = time.monotonic()
        report["phases"][name] = round(now - state["t"], 3)
        state["t"] = now

    def nodes():
        from cura.Scene.CuraSceneNode import CuraSceneNode
        from UM.Scene.Iterator.DepthFirstIterator import DepthFirstIterator

        root = app.getController().getScene().getRoot()
        return [n for n in DepthFirstIterator(root) if isinstance(n, CuraSceneNode) and n.getMeshData()]

    def step():
        try:
            advance()
        except Exception as error:  # report, never hang
            import traceback

            report["errors"].append(traceback.format_exc())
            finish(3)
        QTimer.singleShot(50, step)

    def advance():
        from UM.PluginRegistry import PluginRegistry

        phase = state["phase"]
        if phase == "machine":
            report["boot_s"] = round(time.monotonic() - T0, 3)
            report["machine_added"] = bool(app.getMachineManager().addMachine(args.machine))
            stack = app.getGlobalContainerStack()
            report["plugin_loaded"] = PluginRegistry.getInstance().getPluginObject("LayerCode") is not None \
                if "LayerCode" in PluginRegistry.getInstance().getActivePlugins() else False
            report["settings_present"] = stack.getProperty("layercode_enabled", "value") is not None
            visible = app.getPreferences().getValue("general/visible_settings") or ""
            report["settings_visible"] = "layercode_enabled" in visible.split(";")
            for item in args.set:
                key, _, value = item.partition("=")
                stack.userChanges.setProperty(key, "value", parse_value(value))
            report["settings"] = {item.partition("=")[0]: stack.getProperty(item.partition("=")[0], "value")
                                  for item in args.set}
            post = PluginRegistry.getInstance().getPluginObject("PostProcessingPlugin")
            if post is not None:
                post.loadAllScripts()
                report["post_processing_scripts"] = sorted(getattr(post, "_loaded_scripts", {}))
            mark("machine")
            state["phase"] = "read"
        elif phase == "read":
            app.readLocalFile(QUrl.fromLocalFile(os.path.abspath(args.mesh)), add_to_recent_files=False)
            state["phase"] = "load"
        elif phase == "load":
            found = nodes()
            if found:
                box = found[0].getBoundingBox()
                report["mesh_height_mm"] = round(float(box.height), 4)
                mark("load")
                app.getBackend().forceSlice()
                state["phase"] = "slice"
        elif phase == "slice":
            backend_state = int(getattr(app.getBackend(), "_backend_state", 0))
            if backend_state == 3:  # Done
                mark("cura_slice")
                state["phase"] = "save"
            elif backend_state == 4:
                report["errors"].append("Cura's backend reported an error")
                finish(3)
        elif phase == "save":
            from UM.Mesh.MeshWriter import MeshWriter

            plugin = PluginRegistry.getInstance().getPluginObject("LayerCode") if report.get("plugin_loaded") else None
            device = app.getOutputDeviceManager().getOutputDevice("local_file")
            stack = app.getGlobalContainerStack()
            before = stack.getProperty("layer_height", "value")
            app.getOutputDeviceManager().writeStarted.emit(device)
            mark("write_started_handlers")
            report["after_save"] = {  # the plugin's evaluation at h1 must leave no trace
                "layer_height_before": before, "layer_height": stack.getProperty("layer_height", "value"),
                "user_has_layer_height": stack.userChanges.hasProperty("layer_height", "value"),
                "backend_state": int(getattr(app.getBackend(), "_backend_state", 0))}
            writer = PluginRegistry.getInstance().getPluginObject("GCodeWriter")
            with open(args.out, "w", encoding="utf-8") as handle:
                report["written"] = bool(writer.write(handle, None, MeshWriter.OutputMode.TextMode))
            mark("gcode_writer")
            report["plugin_report"] = dict(plugin.last_report) if plugin is not None else None
            report["check_message"] = plugin.last_check_message if plugin is not None else None
            report["messages"] = [m.getText() for m in app.getVisibleMessages()]
            if not args.compare_coarse:
                finish(0)
            state["coarse"] = list(plugin.last_coarse) if plugin is not None else []
            h1 = plugin.last_report.get("h1", 0.3) if plugin is not None else 0.3
            state["done_events"] = 0

            def on_state(new_state):
                if int(new_state) == 3:
                    state["done_events"] += 1

            state["on_state"] = on_state  # UM signals hold their slots weakly
            app.getBackend().backendStateChange.connect(on_state)
            app.getGlobalContainerStack().userChanges.setProperty("layer_height", "value", h1)
            state["phase"] = "reslice"
            state["forced"] = time.monotonic()
        elif phase == "reslice":
            backend = app.getBackend()
            scene = app.getController().getScene()
            if not state["done_events"] or not (getattr(scene, "gcode_dict", None) or {}).get(0):
                now = time.monotonic()
                current = int(getattr(backend, "_backend_state", 0))
                if (current == 1 and now - state["forced"] > 1.0) or now - state["forced"] > 8.0:
                    backend.forceSlice()  # again if a settings check cancelled the last one, or it stalled
                    state["forced"] = now
                    report["reslice_forced"] = report.get("reslice_forced", 0) + 1
                return
            cura_chunks = scene.gcode_dict[0]
            report["coarse_comparison"] = compare_layers(cura_chunks, state["coarse"])
            mark("cura_coarse_slice")
            finish(0)

    app.initializationFinished.connect(lambda: QTimer.singleShot(50, step))
    def timeout():
        import faulthandler

        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        report["errors"].append(f"timeout in {state['phase']}")
        finish(4)

    QTimer.singleShot(int(args.timeout * 1000), timeout)
    app.run()


if __name__ == "__main__":
    main()
