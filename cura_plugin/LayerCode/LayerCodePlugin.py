"""The Cura side of the plugin: the LayerCode settings, and the splice when G-code is written.

Imports nothing from PyQt (Cura 4.x runs PyQt5, 5.x PyQt6). The coarse slice at h1 = k·h0 is
made with the CuraEngine command line fed every setting Cura evaluates with ``layer_height``
set to h1 for the duration of the evaluation only (no signal is emitted, so Cura's own slice and
its layer view stay as they are); the mesh is the one Cura sends to its own backend.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import struct
import time
from typing import Any, Dict, List, Optional, Tuple

from UM.Application import Application
from UM.Extension import Extension
from UM.Logger import Logger
from UM.Message import Message
from UM.Resources import Resources
from UM.Scene.Iterator.DepthFirstIterator import DepthFirstIterator
from UM.Settings.ContainerRegistry import ContainerRegistry
from UM.Settings.DefinitionContainer import DefinitionContainer
from UM.Settings.SettingDefinition import SettingDefinition

from layercode.errors import LayerCodeError

from . import tagging

CATEGORY = "layercode"
SETTINGS_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "settings.def.json")
BACKEND_DONE = 3  # UM.Backend.Backend.BackendState.Done


class LayerCodePlugin(Extension):
    def __init__(self) -> None:
        super().__init__()
        self._application = Application.getInstance()
        with open(SETTINGS_FILE, encoding="utf-8") as handle:
            self._settings_data = json.load(handle)
        self._message: Optional[Message] = None
        self._backend = None
        self.last_report: Dict[str, Any] = {}  # what the last save did, for tests and the log
        self.last_coarse: List[str] = []
        self.last_check_message = ""  # what the check at the end of Cura's slice said

        ContainerRegistry.getInstance().containerLoadComplete.connect(self._onContainerLoadComplete)
        self._application.globalContainerStackChanged.connect(self._onGlobalStackChanged)
        self._application.getOutputDeviceManager().writeStarted.connect(self._onWriteStarted)
        self._addVisibleSettings()

    # --- settings ------------------------------------------------------------------------------
    def _onContainerLoadComplete(self, container_id: str) -> None:
        registry = ContainerRegistry.getInstance()
        if not registry.isLoaded(container_id):
            return
        containers = registry.findContainers(id=container_id)
        if containers:
            self._addSettings(containers[0])

    def _addSettings(self, container) -> None:
        if not isinstance(container, DefinitionContainer) or container.getMetaDataEntry("type") == "extruder":
            return
        if not container.findDefinitions(key="machine_settings") or container.findDefinitions(key=CATEGORY):
            return
        category = SettingDefinition(CATEGORY, container, None, None)
        category.deserialize(self._settings_data[CATEGORY])
        container.addDefinition(category)
        Logger.log("d", "LayerCode settings added to %s", container.getId())

    def _onGlobalStackChanged(self) -> None:
        stack = self._application.getGlobalContainerStack()
        if stack is not None:
            self._addSettings(stack.getBottom())
            self._addVisibleSettings()
        backend = self._application.getBackend()
        if backend is not None and backend is not self._backend and hasattr(backend, "backendStateChange"):
            backend.backendStateChange.connect(self._onBackendStateChange)
            self._backend = backend

    def _addVisibleSettings(self) -> None:
        preferences = self._application.getPreferences()
        visible = preferences.getValue("general/visible_settings")
        if not visible:
            return
        keys = visible.split(";")
        wanted = [CATEGORY] + list(self._settings_data[CATEGORY]["children"])
        missing = [key for key in wanted if key not in keys]
        if missing:
            preferences.setValue("general/visible_settings", ";".join(keys + missing))

    # --- messages ------------------------------------------------------------------------------
    def _show(self, text: str, kind: str = "ERROR") -> None:
        if self._message is not None:
            self._message.hide()
        kwargs: Dict[str, Any] = {"title": "LayerCode", "lifetime": 0 if kind == "ERROR" else 15}
        message_type = getattr(getattr(Message, "MessageType", None), kind, None)
        if message_type is not None:
            kwargs["message_type"] = message_type
        self._message = Message(text, **kwargs)
        self._message.show()
        self.last_report["message"] = text

    def _showError(self, error: LayerCodeError, saved: bool) -> None:
        text = _sentence(error.message) + (" " + _sentence(error.hint) if error.hint else "")
        text += " The G-code was saved WITHOUT a tag." if saved else " (LayerCode checked this when slicing finished.)"
        self._show(text, "ERROR")
        if not saved:
            self.last_check_message = text

    # --- early check when Cura's slice is done ------------------------------------------------
    def _onBackendStateChange(self, state) -> None:
        if int(state) != BACKEND_DONE:
            return
        stack = self._application.getGlobalContainerStack()
        if stack is None:
            return
        try:
            tag = tagging.read_tag_settings(lambda key: stack.getProperty(key, "value"))
            if not tag.enabled:
                return
            self._plan(stack, tag, self._meshes(self._activePlate()))
        except LayerCodeError as error:
            self._showError(error, saved=False)
        except Exception:
            Logger.logException("e", "LayerCode: checking the plan failed")

    # --- the splice on save --------------------------------------------------------------------
    def _onWriteStarted(self, output_device=None) -> None:
        self.last_report = {"embedded": False}
        try:
            self._embed()
        except LayerCodeError as error:
            self.last_report["error"] = str(error)
            self._showError(error, saved=True)
        except Exception as error:  # a bug must not stop Cura from saving
            Logger.logException("e", "LayerCode: embedding the tag failed")
            self.last_report["error"] = repr(error)
            self._show(f"Embedding the tag failed ({error!r}). The G-code was saved WITHOUT a tag.", "ERROR")

    def _activePlate(self) -> int:
        model = getattr(self._application, "getMultiBuildPlateModel", None)
        return int(model().activeBuildPlate) if model else 0

    def _embed(self) -> None:
        stack = self._application.getGlobalContainerStack()
        if stack is None:
            return
        tag = tagging.read_tag_settings(lambda key: stack.getProperty(key, "value"))
        if not tag.enabled:
            return
        scene = self._application.getController().getScene()
        gcode_dict = getattr(scene, "gcode_dict", None) or {}
        plate = self._activePlate()
        fine = gcode_dict.get(plate)
        if not fine:
            return
        if tagging.is_marked(fine):
            self.last_report.update(embedded=True, already=True)
            return
        start = time.monotonic()
        nodes = self._meshes(plate)
        plan = self._plan(stack, tag, nodes)
        coarse = self._coarseSlice(stack, plan.printing.h1, plan.printing.first_layer, nodes)
        sliced = time.monotonic()
        self.last_report.update(fine_chunks=len(fine), coarse_chunks=len(coarse))
        self.last_coarse = coarse  # kept for diagnostics (tests compare it with Cura's own slice at h1)
        spliced = tagging.splice(list(fine), coarse, plan)
        gcode_dict[plate] = spliced
        setattr(scene, "gcode_dict", gcode_dict)
        done = time.monotonic()
        self.last_report.update(embedded=True, plan=tagging.describe_plan(plan), h1=plan.printing.h1,
                                coarse_slice_s=round(sliced - start, 3), splice_s=round(done - sliced, 3))
        Logger.log("i", "LayerCode: %s", self.last_report)
        self._show("Embedded " + tagging.describe_plan(plan) + ".", "POSITIVE")

    def _plan(self, stack, tag: tagging.TagSettings, nodes):
        values = {key: stack.getProperty(key, "value") for key in
                  ("adaptive_layer_height_enabled", "adhesion_type", "print_sequence", "magic_spiralize")}
        reason = tagging.unsupported_reason(values)
        if reason:
            raise LayerCodeError("LayerCode cannot be embedded: " + reason)
        if not nodes:
            raise LayerCodeError("there is no model on the build plate to embed a tag in")
        top = max(float(vertices[:, 2].max()) for _, vertices in nodes)
        bottom = min(float(vertices[:, 2].min()) for _, vertices in nodes)
        layer_height = float(stack.getProperty("layer_height", "value"))
        first_layer = float(stack.getProperty("layer_height_0", "value"))
        if bottom > first_layer:
            raise LayerCodeError(f"the model floats {bottom:.3f} mm above the build plate; the coding layers "
                                 "are counted from the plate", "turn on 'Automatically drop models to the build plate'")
        return tagging.tag_plan(tag, top, layer_height, first_layer)

    # --- meshes and settings as Cura sends them to its backend ---------------------------------
    def _meshes(self, plate: int) -> List[Tuple[Any, Any]]:
        """(node, triangle vertices in CuraEngine coordinates, z up) of every sliceable node on ``plate``."""
        nodes = []
        for node in DepthFirstIterator(self._application.getController().getScene().getRoot()):
            mesh = node.getMeshData()
            if not (node.callDecoration("isSliceable") and mesh and mesh.getVertices() is not None):
                continue
            if node.callDecoration("getBuildPlateNumber") != plate:
                continue
            if getattr(node, "_outside_buildarea", False) and not node.callDecoration("isNonPrintingMesh"):
                continue
            nodes.append((node, _engine_vertices(node)))
        return nodes

    def _startSliceJob(self):
        backend = self._application.getBackend()
        package = type(backend).__module__.rsplit(".", 1)[0] if backend is not None else "CuraEngineBackend"
        try:
            module = importlib.import_module(package + ".StartSliceJob")
            return module.StartSliceJob(_Recorder())
        except Exception:
            Logger.log("w", "LayerCode: StartSliceJob not available; per-object settings are not passed on")
            return None

    def _coarseSlice(self, stack, h1: float, first_layer: float, nodes) -> List[str]:
        start = time.monotonic()
        job = self._startSliceJob()
        with _layer_height(stack, h1):
            global_settings = {key: stack.getProperty(key, "value") for key in stack.getAllKeys()}
            extruders = []
            for extruder in sorted(stack.extruderList, key=lambda e: int(e.getMetaDataEntry("position"))):
                extruders.append({key: extruder.getProperty(key, "value") for key in extruder.getAllKeys()
                                  if extruder.getProperty(key, "settable_per_extruder")})
            meshes = []
            for node, vertices in nodes:
                settings = {"extruder_nr": node.callDecoration("getActiveExtruderPosition") or 0}
                if job is not None:
                    settings.update(_perObjectSettings(job, node))
                meshes.append((_stl(vertices), settings))
            _expandTokens(job, stack, global_settings, extruders)
        global_settings.update(layer_height=h1, layer_height_0=first_layer)
        for settings in extruders:
            settings.pop("layer_height", None)
        preferences = self._application.getPreferences()
        engine = preferences.getValue("backend/location") or "CuraEngine"
        definition = Resources.getPath(Resources.DefinitionContainers, "fdmprinter.def.json")
        dirs = set()
        for path in [os.path.dirname(definition)] + list(Resources.getAllPathsForType(Resources.DefinitionContainers)):
            dirs.add(path)
            dirs.add(os.path.join(os.path.dirname(path), "extruders"))
        dirs = sorted(d for d in dirs if os.path.isdir(d))
        self.last_report["settings_s"] = round(time.monotonic() - start, 3)
        return tagging.coarse_slice(engine, definition, dirs, global_settings, extruders, meshes)


GCODE_KEYS = ("machine_start_gcode", "machine_end_gcode")
EXTRUDER_GCODE_KEYS = ("machine_extruder_start_code", "machine_extruder_end_code")


def _expandTokens(job, stack, global_settings: Dict[str, Any], extruders: List[Dict[str, Any]]) -> None:
    """Replace {setting} tokens in start/end G-code as Cura does; blank them if that is not possible
    (the splice keeps the fine slice's start and end G-code, so the coarse one's only must parse)."""
    try:
        tokens = {"-1": job._buildReplacementTokens(stack)}
        for extruder in stack.extruderList:
            tokens[str(extruder.getProperty("extruder_nr", "value"))] = job._buildReplacementTokens(extruder)
        job._all_extruders_settings = tokens
        initial = Application.getInstance().getExtruderManager().getInitialExtruderNr()
        for key in GCODE_KEYS:
            global_settings[key] = job._expandGcodeTokens(str(global_settings.get(key, "")), initial)
        for nr, settings in enumerate(extruders):
            for key in EXTRUDER_GCODE_KEYS:
                if key in settings:
                    settings[key] = job._expandGcodeTokens(str(settings[key]), nr)
    except Exception:
        Logger.log("w", "LayerCode: start/end G-code tokens not expanded; the coarse slice gets none")
        for key in GCODE_KEYS:
            global_settings[key] = ""
        for settings in extruders:
            for key in EXTRUDER_GCODE_KEYS:
                settings.pop(key, None)


def _perObjectSettings(job, node) -> Dict[str, Any]:
    """The per-object settings StartSliceJob would send for ``node`` ({} if it cannot say)."""
    recorder = _Recorder()
    try:
        job._handlePerObjectSettings(node, recorder)
    except Exception:
        Logger.logException("w", "LayerCode: per-object settings of %s not passed on", node.getName())
        return {}
    return {s.name: s.value.decode("utf-8") if isinstance(s.value, bytes) else s.value
            for s in recorder.repeated.get("settings", [])}


def _sentence(text: str) -> str:
    text = text.strip()
    text = text[:1].upper() + text[1:]
    return text if text.endswith((".", "!", "?")) else text + "."


class _Recorder:
    """Stands in for an Arcus message: records what StartSliceJob puts into it."""

    def __init__(self) -> None:
        self.repeated: Dict[str, list] = {}
        self.messages: Dict[str, "_Recorder"] = {}

    def addRepeatedMessage(self, name: str) -> "_Recorder":
        child = _Recorder()
        self.repeated.setdefault(name, []).append(child)
        return child

    def getMessage(self, name: str) -> "_Recorder":
        return self.messages.setdefault(name, _Recorder())


@contextlib.contextmanager
def _layer_height(stack, value: float):
    """Evaluate with ``layer_height = value`` in the user container, without emitting any signal."""
    user = stack.userChanges
    had = user.hasProperty("layer_height", "value")
    old = user.getProperty("layer_height", "value") if had else None
    user.setProperty("layer_height", "value", value, set_from_cache=True)
    try:
        yield
    finally:
        if had:
            user.setProperty("layer_height", "value", old, set_from_cache=True)
        else:
            instances = getattr(user, "_instances", None)
            if isinstance(instances, dict):
                instances.pop("layer_height", None)
            else:
                user.removeInstance("layer_height")


def _engine_vertices(node):
    """The node's triangles as StartSliceJob sends them: world transform, then Y-up to Z-up."""
    import numpy

    mesh = node.getMeshData()
    transform = node.getWorldTransformation()
    rot_scale = transform.getTransposed().getData()[0:3, 0:3]
    translate = transform.getData()[:3, 3]
    vertices = mesh.getVertices().dot(rot_scale) + translate
    vertices[:, [1, 2]] = vertices[:, [2, 1]]
    vertices[:, 1] *= -1
    indices = mesh.getIndices()
    if indices is not None:
        vertices = numpy.take(vertices, indices.flatten(), axis=0)
    return numpy.asarray(vertices, dtype=numpy.float64)


def _stl(vertices) -> bytes:
    import numpy

    triangles = numpy.asarray(vertices, dtype="<f4").reshape(-1, 3, 3)
    rows = numpy.zeros(len(triangles), dtype=[("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rows["v"] = triangles
    return b"LayerCode coarse slice".ljust(80, b"\0") + struct.pack("<I", len(rows)) + rows.tobytes()
