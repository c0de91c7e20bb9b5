//  File:   TwoTray.cpp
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

#include <TwoTray.h>

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <vector>

#include <LayerSettings.h>
#include <Logger.h>
#include <MotorCommand.h>
#include <Settings.h>

namespace TwoTray
{

namespace
{
int platformMicrons = 0;
double lastSwapSeconds = 0.0;
double lastStartTurnRevs = 0.0;
}

TrayPlanner& Planner()
{
    static TrayPlanner planner;
    return planner;
}

bool Active()
{
    bool on = PrinterSettings::Instance().GetInt(TWO_TRAY_PLATE) != 0;
    Planner().SetEnabled(on);
    return on;
}

void SetPlatformMicrons(int microns)
{
    platformMicrons = microns;
}

int PlatformMicrons()
{
    return platformMicrons;
}

LayerMoves MovesFrom(const CurrentLayerSettings& cls)
{
    LayerMoves m;
    m.rotationMilliDeg = cls.RotationMilliDegrees;
    m.zLiftMicrons = cls.ZLiftMicrons;
    m.layerThicknessMicrons = cls.LayerThicknessMicrons;
    m.approachRotJerk = cls.ApproachRotJerk;
    m.approachRPM = cls.ApproachRPM;
    m.approachZJerk = cls.ApproachZJerk;
    m.approachMicronsPerSec = cls.ApproachMicronsPerSec;
    return m;
}

SwapSettings SwapSettingsFromPrinterSettings()
{
    Settings& s = PrinterSettings::Instance();
    SwapSettings w;
    w.liftMicrons = s.GetInt(TRAY_SWAP_LIFT);
    w.minLiftMicrons = s.GetInt(TRAY_SWAP_MIN_LIFT);
    w.rpm = s.GetInt(TRAY_SWAP_R_SPEED);
    w.rotJerk = s.GetInt(TRAY_SWAP_R_JERK);
    w.zMicronsPerSec = s.GetInt(TRAY_SWAP_Z_SPEED);
    w.zJerk = s.GetInt(TRAY_SWAP_Z_JERK);
    w.maxZTravelMicrons = s.GetInt(MAX_Z_TRAVEL);
    return w;
}

HomingSettings HomingSettingsFromPrinterSettings()
{
    Settings& s = PrinterSettings::Instance();
    HomingSettings h;
    h.zJerk = s.GetInt(Z_HOMING_JERK);
    h.zMicronsPerSec = s.GetInt(Z_HOMING_SPEED);
    h.zStartPositionMicrons = s.GetInt(Z_START_PRINT_POSITION);
    h.rJerk = s.GetInt(R_HOMING_JERK);
    h.rRPM = s.GetInt(R_HOMING_SPEED);
    h.rHomeAngleMilliDeg = s.GetInt(R_HOMING_ANGLE);
    return h;
}

bool Send(const I_I2C_Device& device, const Batch& batch)
{
    if (!FitsCommandBuffer(batch))
    {
        std::ostringstream msg;
        msg << batch.size() << " motor commands would overflow the motor "
               "controller's buffer";
        Logger::HandleError(TraySwapError, true, msg.str().c_str());
        return false;
    }
    for (size_t i = 0; i < batch.size(); ++i)
        if (!MotorCommand(batch[i].reg, batch[i].action,
                          batch[i].value).Send(device))
            return false;
    return true;
}

bool SendUnJam(const I_I2C_Device& device, const CurrentLayerSettings& cls,
               bool withInterrupt)
{
    Planner().SetSwapSettings(SwapSettingsFromPrinterSettings());
    Batch batch;
    std::string error;
    if (!Planner().PlanUnJam(MovesFrom(cls), platformMicrons, withInterrupt,
                             &batch, &error))
    {
        Logger::HandleError(TraySwapError, true, error.c_str());
        return false;
    }
    return Send(device, batch);
}

bool SendSwap(const I_I2C_Device& device, const CurrentLayerSettings& cls)
{
    TrayPlanner& p = Planner();
    p.SetSwapSettings(SwapSettingsFromPrinterSettings());
    int from = p.CurrentTray();
    Batch batch;
    std::string error;
    lastSwapSeconds = p.SwapSeconds(cls.RotationMilliDegrees, platformMicrons);
    if (!p.PlanSwap(MovesFrom(cls), platformMicrons, p.DueTray(), &batch,
                    &error))
    {
        Logger::HandleError(TraySwapError, true, error.c_str());
        return false;
    }
    std::ostringstream msg;
    msg << "swapping from tray " << from << " to tray " << p.CurrentTray()
        << " at platform height " << platformMicrons << " um";
    Logger::LogMessage(LOG_INFO, msg.str().c_str());
    return Send(device, batch);
}

int StartTurn()
{
    lastStartTurnRevs = 0.0;
    if (!Active())
        return 0;
    int turn = Planner().PlanStartTurn();
    lastStartTurnRevs = std::abs(turn) / (double)FULL_TURN;
    return turn;
}

bool StartPrint(LayerSettings& perLayer, int numLayers, std::string* error)
{
    TrayPlanner& p = Planner();
    bool on = Active();
    SwapSettings s = SwapSettingsFromPrinterSettings();
    if (on && (s.liftMicrons <= 0 || s.minLiftMicrons < 0 || s.rpm <= 0 ||
               s.rotJerk <= 0 || s.zMicronsPerSec <= 0 || s.zJerk <= 0))
    {
        *error = "tray swap settings must be positive";
        return false;
    }
    p.SetSwapSettings(s);
    std::vector<int> schedule(numLayers + 1, NO_TRAY_CHANGE);
    for (int layer = 1; layer <= numLayers; ++layer)
        schedule[layer] = perLayer.GetInt(layer, TRAY_INDEX);
    lastStartTurnRevs = 0.0;
    return p.LoadSchedule(schedule, error);
}

void HandleSwapCommand(bool printing)
{
    if (!Planner().RequestSwap(Active() && printing))
        Logger::LogMessage(LOG_WARNING, "SWAPTRAY ignored: no print in "
                           "progress or TwoTrayPlate is 0");
    else
        Logger::LogMessage(LOG_INFO, "SWAPTRAY: tray swap at the next "
                           "layer boundary");
}

double RemainingSwapSeconds(int layer)
{
    if (!Active())
        return 0.0;
    int rotation = PrinterSettings::Instance().GetInt(ML_ROTATION);
    return Planner().RemainingSwaps(layer) *
           Planner().SwapSeconds(rotation, 0);
}

double LastSwapSeconds()
{
    return lastSwapSeconds;
}

double LastStartTurnRevs()
{
    return lastStartTurnRevs;
}

}  // namespace TwoTray
