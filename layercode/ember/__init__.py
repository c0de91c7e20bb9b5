"""Autodesk Ember print jobs with a tray schedule (two-tray plate, NIR-dye resin on tray 1)."""
