//  File:   TwoTrayUT.cpp
//  Tests of the two-tray patch against the real Motor, Settings,
//  LayerSettings, CommandInterpreter and printer state machine.  With
//  TWO_TRAY_TRACE set to a file name it also writes the I2C bytes of prints
//  with tray swaps there (and to <name>.statemachine), for the patch's motor
//  controller simulator.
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

#include <stdlib.h>
#include <stdio.h>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <typeinfo>
#include <string.h>
#include <sys/stat.h>

#include <CommandInterpreter.h>
#include <Filenames.h>
#include <I_I2C_Device.h>
#include <LayerSettings.h>
#include <Motor.h>
#include <MotorController.h>
#include <PrintEngine.h>
#include <PrinterStateMachine.h>
#include <PrinterStatusQueue.h>
#include <Projector.h>
#include <Settings.h>
#include <Shared.h>
#include <Timer.h>
#include <TwoTray.h>
#include <utils.h>

#include "support/FileUtils.hpp"
#include "support/NullI2C_Device.hpp"

#define SETTINGS (PrinterSettings::Instance())

int mainReturnValue = EXIT_SUCCESS;

void Fail(const char* test, const std::string& message)
{
    std::cout << "%TEST_FAILED% time=0 testname=" << test
              << " (TwoTrayUT) message=" << message << std::endl;
    mainReturnValue = EXIT_FAILURE;
}

// An I2C device that records every write, as the bus would carry it.
class RecordingI2C : public I_I2C_Device
{
public:
    mutable std::vector<std::vector<unsigned char> > writes;
    mutable std::ostringstream trace;

    bool Write(unsigned char data) const
    {
        Record(std::vector<unsigned char>(1, data));
        return true;
    }
    bool Write(unsigned char reg, unsigned char data) const
    {
        std::vector<unsigned char> w;
        w.push_back(reg);
        w.push_back(data);
        Record(w);
        return true;
    }
    bool Write(unsigned char reg, const unsigned char* data, int length) const
    {
        std::vector<unsigned char> w(1, reg);
        w.insert(w.end(), data, data + length);
        Record(w);
        return true;
    }
    unsigned char Read(unsigned char) const { return 0; }
    bool Read(unsigned char, unsigned char*, int) const { return true; }
    unsigned char ReadWhenReady(unsigned char, unsigned char) const
        { return 0; }
    bool ReadWhenReady(unsigned char, unsigned char*, int, unsigned char) const
        { return true; }
    void Note(const std::string& line) const { trace << line << "\n"; }

    // index of the first 6-byte write (reg, action, value) at or after from
    int Find(unsigned char reg, unsigned char action, int value, int from = 0)
    {
        for (int i = from; i < (int)writes.size(); ++i)
        {
            const std::vector<unsigned char>& w = writes[i];
            if (w.size() == 6 && w[0] == reg && w[1] == action &&
                (int)(w[2] | (w[3] << 8) | (w[4] << 16) | (w[5] << 24)) == value)
                return i;
        }
        return -1;
    }
    int FirstMotion()
    {
        for (int i = 0; i < (int)writes.size(); ++i)
            if (writes[i].size() == 6 && (writes[i][0] == MC_ROT_ACTION_REG ||
                                          writes[i][0] == MC_Z_ACTION_REG))
                return i;
        return -1;
    }

private:
    void Record(const std::vector<unsigned char>& w) const
    {
        writes.push_back(w);
        char hex[4];
        trace << "W";
        for (size_t i = 0; i < w.size(); ++i)
        {
            sprintf(hex, " %02x", w[i]);
            trace << hex;
        }
        trace << "\n";
    }
};

CurrentLayerSettings ModelLayer()
{
    CurrentLayerSettings cls = CurrentLayerSettings();
    cls.SeparationRotJerk = SETTINGS.GetInt(ML_SEPARATION_R_JERK);
    cls.SeparationRPM = SETTINGS.GetInt(ML_SEPARATION_R_SPEED);
    cls.RotationMilliDegrees = SETTINGS.GetInt(ML_ROTATION);
    cls.SeparationZJerk = SETTINGS.GetInt(ML_SEPARATION_Z_JERK);
    cls.SeparationMicronsPerSec = SETTINGS.GetInt(ML_SEPARATION_Z_SPEED);
    cls.ZLiftMicrons = SETTINGS.GetInt(ML_Z_LIFT);
    cls.ApproachRotJerk = SETTINGS.GetInt(ML_APPROACH_R_JERK);
    cls.ApproachRPM = SETTINGS.GetInt(ML_APPROACH_R_SPEED);
    cls.ApproachZJerk = SETTINGS.GetInt(ML_APPROACH_Z_JERK);
    cls.ApproachMicronsPerSec = SETTINGS.GetInt(ML_APPROACH_Z_SPEED);
    cls.LayerThicknessMicrons = SETTINGS.GetInt(LAYER_THICKNESS);
    return cls;
}

void SettingsTest()
{
    SETTINGS.RestoreAll();
    if (SETTINGS.GetInt(TWO_TRAY_PLATE) != 0 ||
        SETTINGS.GetInt(TRAY_INDEX) != -1 ||
        SETTINGS.GetInt(TRAY_SWAP_LIFT) != 60000 ||
        SETTINGS.GetInt(TRAY_SWAP_MIN_LIFT) != 20000 ||
        SETTINGS.GetInt(TRAY_SWAP_R_SPEED) != 5 ||
        SETTINGS.GetInt(TRAY_SWAP_R_JERK) != 100000 ||
        SETTINGS.GetInt(TRAY_SWAP_Z_SPEED) != 3000 ||
        SETTINGS.GetInt(TRAY_SWAP_Z_JERK) != 100000)
        Fail("SettingsTest", "unexpected default");
    if (!SETTINGS.SetFromJSONString(
            "{\"Settings\":{\"TraySwapLiftMicrons\": 50000}}") ||
        SETTINGS.GetInt(TRAY_SWAP_LIFT) != 50000)
        Fail("SettingsTest", "could not set TraySwapLiftMicrons");
    // a new job gets the default swap settings back
    SETTINGS.RestoreAllPrintSettings();
    if (SETTINGS.GetInt(TRAY_SWAP_LIFT) != 60000)
        Fail("SettingsTest", "TraySwapLiftMicrons is not a print setting");
}

class CommandSink : public ICommandTarget
{
public:
    Command last = UndefinedCommand;
    void Handle(Command command) { last = command; }
    bool HandleError(ErrorCode, bool, const char*, int) { return false; }
};

void CommandTest()
{
    CommandSink sink;
    CommandInterpreter interpreter(&sink);
    interpreter.Callback(UICommand, EventData(std::string("swaptray\n")));
    if (sink.last != RequestTraySwap)
        Fail("CommandTest", "SWAPTRAY is not interpreted as RequestTraySwap");
}

void PrintTest()
{
    SETTINGS.RestoreAll();
    SETTINGS.Set(TWO_TRAY_PLATE, 1);
    const int layers = 8;
    LayerSettings perLayer;
    // layer 1 on tray 1, then swaps before layers 3, 5 and 8
    perLayer.Load("Layer,TrayIndex\n1,1\n2,1\n3,0\n4,0\n5,1\n6,1\n7,1\n8,0\n");
    std::string error;
    if (!TwoTray::StartPrint(perLayer, layers, &error))
    {
        Fail("PrintTest", "StartPrint: " + error);
        return;
    }
    if (TwoTray::Planner().RemainingSwaps(0) != 3)
        Fail("PrintTest", "expected 3 swaps ahead");

    RecordingI2C i2c;
    {
        Motor motor(i2c);
        motor.GoToStartPosition();
        if (i2c.Find(MC_ROT_ACTION_REG, MC_MOVE, 1800) < 0 ||
            TwoTray::Planner().CurrentTray() != 1)
            Fail("PrintTest", "no start turn to tray 1");
        int zHome = i2c.Find(MC_Z_ACTION_REG, MC_HOME, 330000);
        if (zHome < 0 || i2c.FirstMotion() != zHome)
            Fail("PrintTest", "homing did not lift before rotating");

        CurrentLayerSettings cls = ModelLayer();
        int z = 0;
        for (int layer = 1; layer <= layers; ++layer)
        {
            std::ostringstream mark;
            mark << "E " << layer << " " << perLayer.GetInt(layer, TRAY_INDEX)
                 << " " << (layer == 1 ? 0 : cls.LayerThicknessMicrons);
            i2c.Note(mark.str());
            TwoTray::SetPlatformMicrons(z + cls.ZLiftMicrons);
            motor.Separate(cls);
            if (layer == 6)
            {
                // a jam on tray 1, recovered by the user: resume
                size_t before = i2c.writes.size();
                motor.Approach(cls, true);
                if (i2c.Find(MC_Z_ACTION_REG, MC_MOVE, 60000, before) < 0)
                    Fail("PrintTest", "jam recovery on tray 1 did not lift");
            }
            else
            {
                if (TwoTray::Planner().SwapDueAt(layer + 1))
                    if (!motor.SwapTray(cls))
                        Fail("PrintTest", "SwapTray failed");
                motor.Approach(cls);
            }
            z += cls.LayerThicknessMicrons;
        }
        if (TwoTray::Planner().CurrentTray() != 0)
            Fail("PrintTest", "should end on tray 0");
        motor.GoHome(true, false);
    }
    const char* path = getenv("TWO_TRAY_TRACE");
    if (path)
        std::ofstream(path) << i2c.trace.str();
    SETTINGS.RestoreAll();
}

void StockTest()
{
    // with TwoTrayPlate 0 the stock command sequences are unchanged
    SETTINGS.RestoreAll();
    RecordingI2C i2c;
    Motor motor(i2c);
    motor.GoHome();
    int rHome = i2c.Find(MC_ROT_ACTION_REG, MC_HOME, 3600);
    if (rHome < 0 || i2c.FirstMotion() != rHome)
        Fail("StockTest", "stock homing changed");
    LayerSettings perLayer;
    perLayer.Load("Layer,TrayIndex\n1,0\n2,1\n");
    std::string error;
    if (TwoTray::StartPrint(perLayer, 2, &error) ||
        error.find("TwoTrayPlate") == std::string::npos)
        Fail("StockTest", "tray 1 accepted without TwoTrayPlate");
}

bool InState(PrinterStateMachine* psm, const char* name, bool report = true)
{
    for (PrinterStateMachine::state_iterator s = psm->state_begin();
         s != psm->state_end(); ++s)
        if (strstr(typeid(*s).name(), name) != NULL)
            return true;
    if (!report)
        return false;
    std::cout << "\texpected state " << name << ", in";
    for (PrinterStateMachine::state_iterator s = psm->state_begin();
         s != psm->state_end(); ++s)
        std::cout << " " << typeid(*s).name();
    std::cout << std::endl;
    return false;
}

// The real state machine: layer 1 on tray 0, TrayIndex 1 for layer 2, a
// SWAPTRAY during layer 2 and no TrayIndex for layers 3 and 4.
void StateMachineTest()
{
    const char* test = "StateMachineTest";
    SETTINGS.RestoreAll();
    std::string dataDir = CreateTempDir();
    std::string printDir = dataDir + "/" + PRINT_DATA_NAME;
    mkdir(printDir.c_str(), 0755);
    for (int i = 1; i <= 4; ++i)
        Copy("resources/slices/slice_1.png",
             printDir + "/slice_" + std::to_string(i) + ".png");
    std::ofstream(printDir + "/" + PER_LAYER_SETTINGS_FILE)
        << "Layer,TrayIndex\n1,0\n2,1\n3,\n4,\n";
    SETTINGS.Set(PRINT_DATA_DIR, dataDir);
    SETTINGS.Set(TWO_TRAY_PLATE, 1);
    SETTINGS.Set(DETECT_JAMS, 0);
    SETTINGS.Save();

    RecordingI2C i2c;
    NullI2C_Device nullI2c;
    Motor motor(i2c);
    PrinterStatusQueue statusQueue;
    Timer t1, t2, t3, t4;
    Projector projector(nullI2c);
    PrintEngine pe(false, motor, projector, statusQueue, t1, t2, t3, t4);
    ICallback* cb = &pe;
    unsigned char ok = MC_STATUS_SUCCESS;
    pe.Begin();
    PrinterStateMachine* psm = pe.GetStateMachine();
    cb->Callback(MotorInterrupt, EventData(ok));
    if (!InState(psm, "Home"))
        return Fail(test, "not Home after homing");
    ((ICommandTarget*)&pe)->Handle(Start);
    if (!InState(psm, "MovingToStartPosition"))
        return Fail(test, "print did not start");
    cb->Callback(MotorInterrupt, EventData(ok));
    psm->process_event(EvRightButton());   // skip calibration

    const int wantTray[] = {0, 0, 1, 0, 0};
    const bool swapBefore[] = {false, false, true, true, false};
    int swaps = 0;
    for (int layer = 1; layer <= 4; ++layer)
    {
        if (!InState(psm, "Exposing"))
            return Fail(test, "not exposing layer " + std::to_string(layer));
        if (TwoTray::Planner().CurrentTray() != wantTray[layer])
            return Fail(test, "wrong tray at layer " + std::to_string(layer));
        std::ostringstream mark;
        mark << "E " << layer << " " << wantTray[layer] << " "
             << (layer == 1 ? 0 : SETTINGS.GetInt(LAYER_THICKNESS));
        i2c.Note(mark.str());
        if (layer == 2)
            ((ICommandTarget*)&pe)->Handle(RequestTraySwap);
        cb->Callback(ExposureEnd, EventData(0));
        if (!InState(psm, "Separating"))
            return Fail(test, "not separating");
        cb->Callback(MotorInterrupt, EventData(ok));
        if (layer < 4 && swapBefore[layer + 1])
        {
            if (!InState(psm, "SwappingTray"))
                return Fail(test, "no swap before layer " +
                                  std::to_string(layer + 1));
            ++swaps;
            cb->Callback(MotorInterrupt, EventData(ok));
        }
        if (!InState(psm, "Approaching"))
            return Fail(test, "not approaching");
        // the exposure timer was cut short by the simulated ExposureEnd
        Exposing::ClearPendingExposureInfo();
        cb->Callback(MotorInterrupt, EventData(ok));
    }
    // Homing, or GettingFeedback when smith_state says Internet connected
    if (swaps != 2 || TwoTray::Planner().CurrentTray() != 0 ||
        !(InState(psm, "Homing", false) || InState(psm, "GettingFeedback")))
        Fail(test, "print did not end with two swaps, on tray 0");
    cb->Callback(MotorInterrupt, EventData(ok));
    const char* path = getenv("TWO_TRAY_TRACE");
    if (path)
        std::ofstream(std::string(path) + ".statemachine") << i2c.trace.str();
    RemoveDir(dataDir);
    SETTINGS.RestoreAll();
}

int main(int argc, char** argv)
{
    std::cout << "%SUITE_STARTING% TwoTrayUT" << std::endl;
    std::cout << "%SUITE_STARTED%" << std::endl;

    std::cout << "%TEST_STARTED% SettingsTest (TwoTrayUT)" << std::endl;
    SettingsTest();
    std::cout << "%TEST_FINISHED% time=0 SettingsTest (TwoTrayUT)" << std::endl;

    std::cout << "%TEST_STARTED% CommandTest (TwoTrayUT)" << std::endl;
    CommandTest();
    std::cout << "%TEST_FINISHED% time=0 CommandTest (TwoTrayUT)" << std::endl;

    std::cout << "%TEST_STARTED% PrintTest (TwoTrayUT)" << std::endl;
    PrintTest();
    std::cout << "%TEST_FINISHED% time=0 PrintTest (TwoTrayUT)" << std::endl;

    std::cout << "%TEST_STARTED% StockTest (TwoTrayUT)" << std::endl;
    StockTest();
    std::cout << "%TEST_FINISHED% time=0 StockTest (TwoTrayUT)" << std::endl;

    std::cout << "%TEST_STARTED% StateMachineTest (TwoTrayUT)" << std::endl;
    StateMachineTest();
    std::cout << "%TEST_FINISHED% time=0 StateMachineTest (TwoTrayUT)" << std::endl;

    std::cout << "%SUITE_FINISHED% time=0" << std::endl;
    return mainReturnValue;
}
