"""The tray schedule of a job and its cost in swaps and time (standard library only)."""

from __future__ import annotations

from dataclasses import dataclass

from layercode.ember.settings import MAX_Z_TRAVEL_UM, PATCH_PRINT_SETTINGS
from layercode.errors import LayerCodeError

PLAIN_TRAY, NIR_TRAY = 0, 1


def trays_from_plan(plan, layer_um: int, layer_count: int) -> list[int]:
    """Tray of each printing layer (1-based list order): NIR tray 1 for black coding layers."""
    t = layer_um / 1000.0
    return [NIR_TRAY if plan.color_at((i + 0.5) * t) == "black" else PLAIN_TRAY for i in range(layer_count)]


@dataclass(frozen=True)
class SwapEstimate:
    swaps: int
    seconds_per_swap: float
    clamped_layers: tuple[int, ...]  # layers whose swap lift is cut by the Z headroom

    @property
    def seconds(self) -> float:
        return self.swaps * self.seconds_per_swap


def runs(trays: list[int]) -> list[tuple[int, int, int]]:
    """(first layer, last layer, tray) of each run of equal trays; layers are 1-based."""
    out: list[tuple[int, int, int]] = []
    for i, tray in enumerate(trays, start=1):
        if out and out[-1][2] == tray:
            out[-1] = (out[-1][0], i, tray)
        else:
            out.append((i, i, tray))
    return out


def swap_seconds(settings: dict, lift_um: float) -> float:
    """Time of one swap: lift, a half turn of the plate, lower back (the motors' cruise speeds)."""
    z_speed = settings.get("TraySwapZSpeedMicronsPerSec", PATCH_PRINT_SETTINGS["TraySwapZSpeedMicronsPerSec"])
    rpm = settings.get("TraySwapRPM", PATCH_PRINT_SETTINGS["TraySwapRPM"])
    return 2 * lift_um / z_speed + 0.5 * 60.0 / rpm


def estimate_swaps(trays: list[int], layer_um: int, settings: dict) -> SwapEstimate:
    """Swaps and their time; refuses a swap where the headroom is under the minimum safe lift."""
    lift = settings.get("TraySwapLiftMicrons", PATCH_PRINT_SETTINGS["TraySwapLiftMicrons"])
    min_lift = settings.get("TraySwapMinLiftMicrons", PATCH_PRINT_SETTINGS["TraySwapMinLiftMicrons"])
    separation_lift = settings.get("ModelZLiftMicrons", 2000)
    total, swaps, clamped = 0.0, 0, []
    for layer in range(2, len(trays) + 1):
        if trays[layer - 1] == trays[layer - 2]:
            continue
        height = (layer - 1) * layer_um + separation_lift
        headroom = MAX_Z_TRAVEL_UM - height
        if headroom < min_lift:
            raise LayerCodeError(
                f"the tray swap before layer {layer} needs a lift of at least {min_lift} µm but only "
                f"{headroom} µm of Z travel is left",
                "the part is too tall for a swap at that height: lower the part or its top coding layers",
            )
        used = min(lift, headroom)
        if used < lift:
            clamped.append(layer)
        total += swap_seconds(settings, used)
        swaps += 1
    return SwapEstimate(swaps, total / swaps if swaps else 0.0, tuple(clamped))
