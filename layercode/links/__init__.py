"""Printer links: Ember (USB discovery, HTTP API, SSH/scp fallback) and Marlin (serial).

- ember_usb: find an Ember's USB network gadget (pyusb); ember_http: smith-server's API;
  ember_ssh: the same over ssh/scp; ember: one link with HTTP → SSH fallback.
- marlin: line numbers, checksums, responses and the G-code streamer; control:
  pause/resume/cancel requests; progress: the progress bar.
"""
