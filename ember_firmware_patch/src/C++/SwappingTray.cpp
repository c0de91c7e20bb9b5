//  File:   SwappingTray.cpp
//  The printer state between Separating and Approaching in which the
//  two-tray plate turns to the other tray.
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

#include <PrinterStateMachine.h>
#include <PrintEngine.h>

#define TWO_TRAY_ENGINE context<PrinterStateMachine>().GetPrintEngine()

// The swap motion has been sent by whoever transits here.
SwappingTray::SwappingTray(my_context ctx) : my_base(ctx)
{
    UISubState uiSubState = TWO_TRAY_ENGINE->PauseRequested() ? AboutToPause :
                                                                NoUISubState;
    TWO_TRAY_ENGINE->SendStatus(SwappingTrayState, Entering, uiSubState);

    // re-entered through deep history after the door was opened
    if (context<PrinterStateMachine>()._motionCompleted)
        post_event(EvMotionCompleted());
}

SwappingTray::~SwappingTray()
{
    TWO_TRAY_ENGINE->SendStatus(SwappingTrayState, Leaving);
}

// The platform is back at its separation height over the new tray: continue
// with the normal approach.
sc::result SwappingTray::react(const EvMotionCompleted&)
{
    context<PrinterStateMachine>().SendMotorCommand(Approach);
    return transit<Approaching>();
}
