"""The onboard runtime: camera → odometry → autopilot link, with detection and recording
beside it, in threads that never wait on each other (see :mod:`aeroinspect.onboard.pipeline`)."""
