"""Ember print-setting keys and their types, as the firmware checks them (standard library only).

Upstream (spark3dp/ember-firmware v3.2, Settings.cpp) refuses a ``printsettings`` file that
names an unknown key or gives a value of the wrong JSON type: integer settings must be written
without a decimal point, ``…Sec`` settings with one (an int is accepted where a double is
expected, but we always write the double). The defaults below are upstream's.
"""

from __future__ import annotations

# Print-specific settings of stock firmware 3.2 (name -> default; the type is the default's).
STOCK_PRINT_SETTINGS: dict[str, object] = {
    "JobName": "", "UserName": "", "JobID": "", "PrintFile": "",
    "LayerThicknessMicrons": 25, "FirstExposureSec": 5.0, "BurnInLayers": 1,
    "BurnInExposureSec": 4.0, "ModelExposureSec": 2.5, "RotateHomeOnApproach": 0, "UsePatternMode": 0,
}
for _prefix, _rpm in (("First", 6), ("BurnIn", 11), ("Model", 12)):
    STOCK_PRINT_SETTINGS.update({
        f"{_prefix}SeparationRotJerk": 100000, f"{_prefix}SeparationRPM": _rpm,
        f"{_prefix}ApproachRotJerk": 100000, f"{_prefix}ApproachRPM": _rpm,
        f"{_prefix}ZLiftMicrons": 2000, f"{_prefix}SeparationZJerk": 100000,
        f"{_prefix}SeparationMicronsPerSec": 3000, f"{_prefix}ApproachZJerk": 100000,
        f"{_prefix}ApproachMicronsPerSec": 3000, f"{_prefix}RotationMilliDegrees": 60000,
        f"{_prefix}ExposureWaitMS": 0, f"{_prefix}SeparationWaitMS": 0, f"{_prefix}ApproachWaitMS": 0,
        f"{_prefix}PressMicrons": 0, f"{_prefix}PressMicronsPerSec": 3000, f"{_prefix}PressWaitMS": 0,
        f"{_prefix}UnPressMicronsPerSec": 3000,
    })
del _prefix, _rpm

# Print settings added by our two-tray patch (ember_firmware_patch/README.md, "Settings and commands").
PATCH_PRINT_SETTINGS: dict[str, object] = {
    "TrayIndex": -1,
    "TraySwapLiftMicrons": 60000,
    "TraySwapMinLiftMicrons": 20000,
    "TraySwapRPM": 5,
    "TraySwapRotJerk": 100000,
    "TraySwapZSpeedMicronsPerSec": 3000,
    "TraySwapZJerk": 100000,
}

# Printer facts used for checks and estimates (upstream printer-setting defaults).
MAX_Z_TRAVEL_UM = 160000
LAYER_EXTRA_SEC = 0.660
IMAGE_WIDTH, IMAGE_HEIGHT = 1280, 800
PIXEL_UM = 50
BUILD_MM = (64.0, 40.0, 134.0)
LAYER_THICKNESSES_UM = (10, 25, 50, 100)
MIN_LAYER_UM, MAX_LAYER_UM = 10, 100


def known_settings(patched: bool) -> dict[str, object]:
    return {**STOCK_PRINT_SETTINGS, **(PATCH_PRINT_SETTINGS if patched else {})}


def type_name(value: object) -> str:
    if isinstance(value, bool):
        return "bool"
    return {int: "int", float: "float", str: "string"}.get(type(value), type(value).__name__)


def setting_type_ok(expected: object, actual: object) -> bool:
    """Upstream's AreSameType: int for int; int or float for float; string for string."""
    if isinstance(actual, bool) or isinstance(expected, bool):
        return False
    if isinstance(expected, int):
        return isinstance(actual, int)
    if isinstance(expected, float):
        return isinstance(actual, (int, float))
    return isinstance(expected, str) and isinstance(actual, str)
