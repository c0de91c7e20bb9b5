//  File:   TwoTrayNames.h
//  Names of the two-tray settings, command, state and status key.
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

#ifndef TWOTRAYNAMES_H
#define TWOTRAYNAMES_H

// printer setting: 1 = the two-tray plate is fitted
constexpr const char* TWO_TRAY_PLATE          = "TwoTrayPlate";
// print settings (TrayIndex is normally a per-layer column)
constexpr const char* TRAY_INDEX              = "TrayIndex";
constexpr const char* TRAY_SWAP_LIFT          = "TraySwapLiftMicrons";
constexpr const char* TRAY_SWAP_MIN_LIFT      = "TraySwapMinLiftMicrons";
constexpr const char* TRAY_SWAP_R_SPEED       = "TraySwapRPM";
constexpr const char* TRAY_SWAP_R_JERK        = "TraySwapRotJerk";
constexpr const char* TRAY_SWAP_Z_SPEED       = "TraySwapZSpeedMicronsPerSec";
constexpr const char* TRAY_SWAP_Z_JERK        = "TraySwapZJerk";

constexpr const char* CMD_SWAP_TRAY           = "SWAPTRAY";
constexpr const char* SWAPPING_TRAY_STATE     = "SwappingTray";
constexpr const char* TRAY_INDEX_PS_KEY       = "tray_index";

#endif  // TWOTRAYNAMES_H
