"""Tests of the rig's drivers without the devices: loopback fakes of their servers and substitutes
of the ur-rtde classes (fakes.py); every fake binds 127.0.0.x, has bounded loops and stops itself."""
