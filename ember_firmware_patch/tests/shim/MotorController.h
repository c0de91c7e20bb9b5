// Shim for compiling TrayPlanner without the Ember firmware tree: the motor
// controller protocol constants used by TrayPlanner (values as documented for
// the Ember motor controller's I2C protocol).
// Part of the LayerCode two-tray patch (GPL-2.0-or-later).
#ifndef MOTORCONTROLLER_H
#define MOTORCONTROLLER_H

#include <stdint.h>

constexpr uint8_t MC_GENERAL_REG      = 0xA1;
constexpr uint8_t MC_ROT_SETTINGS_REG = 0xA2;
constexpr uint8_t MC_ROT_ACTION_REG   = 0xA3;
constexpr uint8_t MC_Z_SETTINGS_REG   = 0xA4;
constexpr uint8_t MC_Z_ACTION_REG     = 0xA5;
constexpr uint8_t MC_STATUS_REG       = 0x30;

constexpr uint8_t MC_INTERRUPT = 1;
constexpr uint8_t MC_RESET     = 2;
constexpr uint8_t MC_CLEAR     = 3;
constexpr uint8_t MC_PAUSE     = 4;
constexpr uint8_t MC_RESUME    = 5;
constexpr uint8_t MC_ENABLE    = 6;
constexpr uint8_t MC_DISABLE   = 7;

constexpr uint8_t MC_STEP_ANGLE    = 1;
constexpr uint8_t MC_UNITS_PER_REV = 2;
constexpr uint8_t MC_MICROSTEPPING = 3;
constexpr uint8_t MC_JERK          = 4;
constexpr uint8_t MC_SPEED         = 5;

constexpr uint8_t MC_MOVE = 1;
constexpr uint8_t MC_HOME = 2;

#endif  // MOTORCONTROLLER_H
