//  File:   SwappingTray.h
//  The printer state between Separating and Approaching in which the
//  two-tray plate turns to the other tray.  Included at the end of
//  PrinterStateMachine.h.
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

#ifndef SWAPPINGTRAY_H
#define SWAPPINGTRAY_H

class SwappingTray : public sc::state<SwappingTray, PrintingLayer>
{
public:
    SwappingTray(my_context ctx);
    ~SwappingTray();
    typedef sc::custom_reaction< EvMotionCompleted > reactions;
    sc::result react(const EvMotionCompleted&);
};

#endif  // SWAPPINGTRAY_H
