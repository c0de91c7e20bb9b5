//  File:   TrayPlanner.cpp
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

#include <TrayPlanner.h>

#include <algorithm>
#include <cstdlib>
#include <sstream>

namespace TwoTray
{

namespace
{

MotorCmd General(uint8_t action)
{
    MotorCmd c = {MC_GENERAL_REG, action, 0};
    return c;
}

MotorCmd Cmd(uint8_t reg, uint8_t action, int32_t value)
{
    MotorCmd c = {reg, action, value};
    return c;
}

// Rotation speed and jerk, then a relative move (skipped when zero, since
// the motor controller refuses zero values).
void AddRotation(Batch& b, int32_t deciDegrees)
{
    if (deciDegrees != 0)
        b.push_back(Cmd(MC_ROT_ACTION_REG, MC_MOVE, deciDegrees));
}

void AddZ(Batch& b, int32_t microns)
{
    if (microns != 0)
        b.push_back(Cmd(MC_Z_ACTION_REG, MC_MOVE, microns));
}

void SetRotation(Batch& b, int jerk, int rpm)
{
    b.push_back(Cmd(MC_ROT_SETTINGS_REG, MC_JERK, jerk));
    b.push_back(Cmd(MC_ROT_SETTINGS_REG, MC_SPEED, rpm * RPM_TO_UNITS_PER_MIN));
}

void SetZ(Batch& b, int jerk, int micronsPerSec)
{
    b.push_back(Cmd(MC_Z_SETTINGS_REG, MC_JERK, jerk));
    b.push_back(Cmd(MC_Z_SETTINGS_REG, MC_SPEED,
                    micronsPerSec * UM_PER_SEC_TO_UM_PER_MIN));
}

bool Fail(std::string* error, const std::string& message)
{
    if (error)
        *error = message;
    return false;
}

}  // namespace

std::vector<uint8_t> I2CBytes(const MotorCmd& cmd)
{
    if (cmd.reg == MC_GENERAL_REG)
        return std::vector<uint8_t>(1, cmd.action);
    uint32_t v = static_cast<uint32_t>(cmd.value);
    std::vector<uint8_t> bytes;
    bytes.push_back(cmd.reg);
    bytes.push_back(cmd.action);
    for (int shift = 0; shift < 32; shift += 8)
        bytes.push_back(static_cast<uint8_t>((v >> shift) & 0xFF));
    return bytes;
}

bool FitsCommandBuffer(const Batch& batch)
{
    return (int)batch.size() <= AVR_COMMAND_CAPACITY;
}

TrayPlanner::TrayPlanner() :
_enabled(false),
_tray(0),
_dueTray(0),
_swapPending(false)
{
    LoadSchedule(std::vector<int>(1, NO_TRAY_CHANGE), NULL);
}

bool TrayPlanner::LoadSchedule(const std::vector<int>& trayIndexByLayer,
                               std::string* error)
{
    int n = std::max(0, (int)trayIndexByLayer.size() - 1);
    for (int layer = 1; layer <= n; ++layer)
    {
        int t = trayIndexByLayer[layer];
        if (t != NO_TRAY_CHANGE && t != 0 && t != 1)
        {
            std::ostringstream msg;
            msg << "layer " << layer << ": TrayIndex " << t
                << " is not -1, 0 or 1";
            return Fail(error, msg.str());
        }
        if (t == 1 && !_enabled)
        {
            std::ostringstream msg;
            msg << "layer " << layer
                << " asks for tray 1 but TwoTrayPlate is 0";
            return Fail(error, msg.str());
        }
    }
    _schedule.assign(trayIndexByLayer.begin(), trayIndexByLayer.end());
    if (_schedule.empty())
        _schedule.push_back(NO_TRAY_CHANGE);
    _swapPending = false;

    // _swapsFrom[c][k]: swaps at the boundaries before layers k..n when the
    // tray before layer k is c.
    for (int c = 0; c < 2; ++c)
        _swapsFrom[c].assign(n + 2, 0);
    for (int k = n; k >= 1; --k)
        for (int c = 0; c < 2; ++c)
        {
            int t = _schedule[k] == NO_TRAY_CHANGE ? c : _schedule[k];
            _swapsFrom[c][k] = (t != c ? 1 : 0) + _swapsFrom[t][k + 1];
        }
    return true;
}

bool TrayPlanner::RequestSwap(bool printing)
{
    if (!_enabled || !printing)
        return false;
    _swapPending = true;
    return true;
}

int TrayPlanner::TargetTray(int layer) const
{
    if (layer >= 1 && layer <= NumLayers() &&
        _schedule[layer] != NO_TRAY_CHANGE)
        return _schedule[layer];
    return _swapPending ? 1 - _tray : _tray;
}

bool TrayPlanner::SwapDueAt(int nextLayer)
{
    if (!_enabled || nextLayer < 2 || nextLayer > NumLayers())
        return false;
    _dueTray = TargetTray(nextLayer);
    bool due = _dueTray != _tray;
    if (!due)
        _swapPending = false;
    return due;
}

Batch TrayPlanner::PlanGoHome(const HomingSettings& h, bool withInterrupt,
                              bool rotateHome, bool stayOpen)
{
    Batch b;
    // lift clear of both trays' walls before any rotation
    SetZ(b, h.zJerk, h.zMicronsPerSec);
    b.push_back(Cmd(MC_Z_ACTION_REG, MC_HOME, -2 * h.zStartPositionMicrons));

    SetRotation(b, h.rJerk, h.rRPM);
    if (rotateHome)
    {
        b.push_back(Cmd(MC_ROT_ACTION_REG, MC_HOME, FULL_TURN));
        _tray = 0;
    }
    if (!stayOpen)
        AddRotation(b, h.rHomeAngleMilliDeg / MILLIDEGREES_PER_UNIT);

    if (withInterrupt)
        b.push_back(General(MC_INTERRUPT));
    return b;
}

int TrayPlanner::PlanStartTurn()
{
    if (!_enabled)
        return 0;
    int target = TargetTray(1);
    _swapPending = false;
    if (target == _tray)
        return 0;
    int turn = _tray == 0 ? HALF_TURN : -HALF_TURN;
    _tray = target;
    return turn;
}

Batch TrayPlanner::PlanApproach(const LayerMoves& m, bool homeOnApproach) const
{
    Batch b;
    SetRotation(b, m.approachRotJerk, m.approachRPM);
    int rotation = m.rotationMilliDeg / MILLIDEGREES_PER_UNIT;
    if (rotation != 0)
    {
        if (homeOnApproach && _tray == 0)
            b.push_back(Cmd(MC_ROT_ACTION_REG, MC_HOME, 2 * rotation));
        else
            AddRotation(b, rotation);
    }
    SetZ(b, m.approachZJerk, m.approachMicronsPerSec);
    AddZ(b, m.layerThicknessMicrons - m.zLiftMicrons);
    b.push_back(General(MC_INTERRUPT));
    return b;
}

int TrayPlanner::LiftFor(int platformMicrons) const
{
    return std::max(0, std::min(_swap.liftMicrons,
                                _swap.maxZTravelMicrons - platformMicrons));
}

bool TrayPlanner::PlanUnJam(const LayerMoves& m, int platformMicrons,
                            bool withInterrupt, Batch* out,
                            std::string* error) const
{
    Batch b;
    int rotation = m.rotationMilliDeg / MILLIDEGREES_PER_UNIT;
    if (_enabled && _tray == 1)
    {
        int lift = LiftFor(platformMicrons);
        if (lift < _swap.minLiftMicrons)
        {
            std::ostringstream msg;
            msg << "jam recovery on tray 1 needs a lift of "
                << _swap.minLiftMicrons << " um, only " << lift
                << " um of headroom";
            return Fail(error, msg.str());
        }
        SetZ(b, _swap.zJerk, _swap.zMicronsPerSec);
        AddZ(b, lift);
        SetRotation(b, _swap.rotJerk, _swap.rpm);
        b.push_back(Cmd(MC_ROT_ACTION_REG, MC_HOME, FULL_TURN));
        // the home flag marks tray 0: turn back the way the homing came,
        // to tray 1, before lowering
        AddRotation(b, -HALF_TURN);
        AddZ(b, -lift);
    }
    else
    {
        // upstream's recovery; speed and jerk are those of the separation
        b.push_back(Cmd(MC_ROT_ACTION_REG, MC_HOME, FULL_TURN));
    }
    AddRotation(b, -rotation);
    if (withInterrupt)
        b.push_back(General(MC_INTERRUPT));
    *out = b;
    return true;
}

bool TrayPlanner::PlanSwap(const LayerMoves& m, int platformMicrons,
                           int targetTray, Batch* out, std::string* error)
{
    if (!_enabled)
        return Fail(error, "TwoTrayPlate is 0");
    if (targetTray == _tray)
        return Fail(error, "already on the requested tray");
    if (targetTray != 0 && targetTray != 1)
        return Fail(error, "tray index must be 0 or 1");
    int lift = LiftFor(platformMicrons);
    if (lift < _swap.minLiftMicrons)
    {
        std::ostringstream msg;
        msg << "a tray swap needs a lift of " << _swap.minLiftMicrons
            << " um, only " << lift << " um of headroom at a platform height of "
            << platformMicrons << " um";
        return Fail(error, msg.str());
    }

    int rotation = m.rotationMilliDeg / MILLIDEGREES_PER_UNIT;
    int turn = _tray == 0 ? HALF_TURN : -HALF_TURN;
    Batch b;
    SetRotation(b, _swap.rotJerk, _swap.rpm);
    AddRotation(b, rotation);
    SetZ(b, _swap.zJerk, _swap.zMicronsPerSec);
    AddZ(b, lift);
    AddRotation(b, turn);
    AddZ(b, -lift);
    AddRotation(b, -rotation);
    b.push_back(General(MC_INTERRUPT));

    _tray = targetTray;
    _swapPending = false;
    *out = b;
    return true;
}

double TrayPlanner::SwapSeconds(int rotationMilliDeg, int platformMicrons) const
{
    double rotationUnits = 2.0 * std::abs(rotationMilliDeg) /
                           MILLIDEGREES_PER_UNIT + HALF_TURN;
    double seconds = rotationUnits / FULL_TURN / _swap.rpm * 60.0;
    seconds += 2.0 * LiftFor(platformMicrons) / _swap.zMicronsPerSec;
    return seconds;
}

double TrayPlanner::UnJamExtraSeconds(int platformMicrons) const
{
    if (!(_enabled && _tray == 1))
        return 0.0;
    // a full turn to find the flag, half a turn back, lift and lower
    return 1.5 / _swap.rpm * 60.0 +
           2.0 * LiftFor(platformMicrons) / _swap.zMicronsPerSec;
}

int TrayPlanner::RemainingSwaps(int layer) const
{
    int n = NumLayers();
    if (!_enabled || layer >= n)
        return 0;
    int next = std::max(layer + 1, 1);
    int t = TargetTray(next);
    int first = (next >= 2 && t != _tray) ? 1 : 0;
    return first + _swapsFrom[t][next + 1];
}

}  // namespace TwoTray
