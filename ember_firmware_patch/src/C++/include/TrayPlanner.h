//  File:   TrayPlanner.h
//  Two-tray plate: tray tracking, motor command plans for tray swaps,
//  homing and jam recovery, and swap time estimates.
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
//
//  This file depends only on the C++ standard library and on the protocol
//  constants of MotorController.h, so that it compiles on its own.

#ifndef TRAYPLANNER_H
#define TRAYPLANNER_H

#include <stdint.h>
#include <string>
#include <vector>

#include <MotorController.h>

namespace TwoTray
{

// Rotation on the wire is in deci-degrees of the tray.
constexpr int HALF_TURN = 1800;
constexpr int FULL_TURN = 3600;
constexpr int MILLIDEGREES_PER_UNIT = 100;
constexpr int RPM_TO_UNITS_PER_MIN = FULL_TURN;
constexpr int UM_PER_SEC_TO_UM_PER_MIN = 60;
// The motor controller buffers 128 bytes of 6-byte commands.
constexpr int AVR_COMMAND_CAPACITY = 128 / 6;
constexpr int NO_TRAY_CHANGE = -1;

// One motor controller command.  reg == MC_GENERAL_REG: a one-byte general
// command (action), otherwise register, action and a 32-bit value.
struct MotorCmd
{
    uint8_t reg;
    uint8_t action;
    int32_t value;
};
typedef std::vector<MotorCmd> Batch;

// Bytes written on the I2C bus for one command.
std::vector<uint8_t> I2CBytes(const MotorCmd& cmd);

struct SwapSettings
{
    int liftMicrons = 60000;
    int minLiftMicrons = 20000;
    int rpm = 5;
    int rotJerk = 100000;
    int zMicronsPerSec = 3000;
    int zJerk = 100000;
    int maxZTravelMicrons = 160000;
};

// Settings used by homing (upstream's R/Z homing settings).
struct HomingSettings
{
    int zJerk = 500000;
    int zMicronsPerSec = 3000;
    int zStartPositionMicrons = -165000;
    int rJerk = 100000;
    int rRPM = 5;
    int rHomeAngleMilliDeg = -60000;
};

// The per-layer moves between exposures (from CurrentLayerSettings).
struct LayerMoves
{
    int rotationMilliDeg = 60000;
    int zLiftMicrons = 2000;
    int layerThicknessMicrons = 25;
    int approachRotJerk = 100000;
    int approachRPM = 12;
    int approachZJerk = 100000;
    int approachMicronsPerSec = 3000;
};

// Tracks which tray of a two-tray plate is under the build platform and
// plans the motor commands that change or restore it.  Tray 0 is the tray
// at the rotation home flag; tray 1 is the one 180 degrees away.  Every plan
// updates the tracked tray as if the commands completed; a failed motion
// ends in the Error state, whose homing resets the tracking.
class TrayPlanner
{
public:
    TrayPlanner();

    void SetEnabled(bool enabled) { _enabled = enabled; }
    bool Enabled() const { return _enabled; }
    void SetSwapSettings(const SwapSettings& s) { _swap = s; }
    const SwapSettings& GetSwapSettings() const { return _swap; }

    // Schedule: trayIndexByLayer[l] for layers 1..N (element 0 unused);
    // -1 keeps the current tray.  Returns false with a message on bad values.
    bool LoadSchedule(const std::vector<int>& trayIndexByLayer,
                      std::string* error);
    int NumLayers() const { return (int)_schedule.size() - 1; }

    int CurrentTray() const { return _tray; }
    bool SwapPending() const { return _swapPending; }
    // SWAPTRAY: swap at the next layer boundary.  False if not possible.
    bool RequestSwap(bool printing);

    // Tray wanted for layer 'layer' given the current state.
    int TargetTray(int layer) const;
    // Called once at the boundary before 'nextLayer': true if a swap is
    // due there.  A pending request overridden by an explicit TrayIndex is
    // dropped here.
    bool SwapDueAt(int nextLayer);
    // The tray chosen by the last SwapDueAt that returned true.
    int DueTray() const { return _dueTray; }

    // Homing (two-tray order: Z up first, then rotation).
    Batch PlanGoHome(const HomingSettings& h, bool withInterrupt,
                     bool rotateHome, bool stayOpen);
    // Extra rotation (0 or HALF_TURN) to add at the top before lowering to
    // the start position, so that layer 1 is exposed on its tray.  Updates
    // the tracked tray.
    int PlanStartTurn();
    // Approach as upstream, but never homing the rotation on tray 1 (the
    // home flag would bring tray 0 back).
    Batch PlanApproach(const LayerMoves& m, bool homeOnApproach) const;
    // Jam recovery as upstream on tray 0; on tray 1 the platform is lifted,
    // the rotation homed, turned back 180 degrees to tray 1 and lowered before the
    // separation rotation.  platformMicrons: platform height above the PDMS.
    bool PlanUnJam(const LayerMoves& m, int platformMicrons,
                   bool withInterrupt, Batch* out, std::string* error) const;
    // The swap to TargetTray: rotate back over the current tray, lift, turn
    // exactly 180 degrees (tray 0 -> 1 clockwise, 1 -> 0 counter-clockwise),
    // lower to the same height, rotate to the separated position, interrupt.
    bool PlanSwap(const LayerMoves& m, int platformMicrons, int targetTray,
                  Batch* out, std::string* error);

    // Lift actually used at the given platform height (clamped to headroom).
    int LiftFor(int platformMicrons) const;
    // Motion times, seconds, assuming infinite jerk (as upstream does).
    double SwapSeconds(int rotationMilliDeg, int platformMicrons) const;
    double UnJamExtraSeconds(int platformMicrons) const;
    // Swaps still to come at the boundaries before layers > layer.
    int RemainingSwaps(int layer) const;
    // True when on tray 1 with jam detection unusable (the rotation sensor
    // flag marks tray 0 only).
    bool JamSensorBlind() const { return _enabled && _tray == 1; }

private:
    bool _enabled;
    SwapSettings _swap;
    std::vector<int> _schedule;
    std::vector<int> _swapsFrom[2];
    int _tray;
    int _dueTray;
    bool _swapPending;
};

// Check a batch against the motor controller's command buffer.
bool FitsCommandBuffer(const Batch& batch);

}  // namespace TwoTray

#endif  // TRAYPLANNER_H
