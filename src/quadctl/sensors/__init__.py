"""Sensors and estimation in the loop: an IMU (:mod:`quadctl.sensors.imu`), an attitude estimator
(:mod:`quadctl.sensors.estimators`) and the sensors stage that flies them (:mod:`quadctl.sensors.stage`)."""
