"""The controller behind a socket: ``hneuro serve`` (:mod:`hneuro.device.server`) answers a
device's measurements with commands in the messages of :mod:`hneuro.device.protocol`;
``hneuro device-sim`` (:mod:`hneuro.device.devicesim`) is a simulated device flying a swing
against it in wall-clock time, with a watchdog. Guide: docs/device.md."""
