"""Temporary alias of drake_phri.hardware.hardware_collect, for one caller only:
drake_phri/experiments/train.py line 120 still imports HardwareDataStation from here.
Delete this file once that line reads `from drake_phri.hardware.hardware_collect
import HardwareDataStation` (the one import from station/ up into hardware/)."""

from drake_phri.hardware.hardware_collect import HardwareDataStation

__all__ = ["HardwareDataStation"]
