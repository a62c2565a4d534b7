"""The real rig behind the backend protocol: UR5 (ur-rtde), Robotiq 2F-85 (URCap socket), SR305
(pyrealsense2) and Axia80 (pynetft), composed by `HardwareBackend`; `rig check`, camera
calibration and the dry run. The vendors' SDKs are imported only when a device is built
(`sdk.py`), so importing this package needs none of them."""

from .backend import HardwareBackend, RigDevices, connect_rig

__all__ = ["HardwareBackend", "RigDevices", "connect_rig"]
