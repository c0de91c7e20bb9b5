//  File:   TwoTray.h
//  Connects the TrayPlanner to smith: settings, per-layer schedule, the
//  motor controller and time estimates.
//
//  Part of the LayerCode two-tray patch for the Ember firmware.
//
//  This program is free software; you can redistribute it and/or
//  modify it under the terms of the GNU General Public License
//  as published by the Free Software Foundation; either version 2
//  of the License, or (at your option) any later version.
//
//  This program is distributed in the hope that it will be useful,
//  but WITHOUT ANY WARRANTY; without even the implied warranty of
//  MERCHANTABILITY or FITNESS FOR A PARTICULAR PURPOSE.  See the
//  GNU General Public License for more details.

#ifndef TWOTRAY_H
#define TWOTRAY_H

#include <string>

#include <TrayPlanner.h>
#include <TwoTrayNames.h>

class I_I2C_Device;
class LayerSettings;
struct CurrentLayerSettings;

namespace TwoTray
{

// The one planner shared by PrintEngine, Motor and the state machine.
TrayPlanner& Planner();
// True when TwoTrayPlate is 1 (also keeps the planner's flag in step).
bool Active();

// Platform height above the PDMS after the current separation, microns.
void SetPlatformMicrons(int microns);
int PlatformMicrons();

LayerMoves MovesFrom(const CurrentLayerSettings& cls);
SwapSettings SwapSettingsFromPrinterSettings();
HomingSettings HomingSettingsFromPrinterSettings();

// Send a batch as upstream MotorCommands.  Refuses batches that would
// overflow the motor controller's command buffer.
bool Send(const I_I2C_Device& device, const Batch& batch);
bool SendUnJam(const I_I2C_Device& device, const CurrentLayerSettings& cls,
               bool withInterrupt);
bool SendSwap(const I_I2C_Device& device, const CurrentLayerSettings& cls);

// Extra rotation (deci-degrees) for the start position move, so that
// layer 1 is exposed on its tray.
int StartTurn();
// At START: read the swap settings and the TrayIndex of every layer.
bool StartPrint(LayerSettings& perLayer, int numLayers, std::string* error);
// SWAPTRAY command.
void HandleSwapCommand(bool printing);
// Seconds for the swaps still to come after 'layer'.
double RemainingSwapSeconds(int layer);
// Seconds of the last planned swap (for its motor timeout).
double LastSwapSeconds();
// Revolutions of the extra turn added to the last start position move.
double LastStartTurnRevs();

}  // namespace TwoTray

#endif  // TWOTRAY_H
