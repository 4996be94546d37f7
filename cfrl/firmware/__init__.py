"""The simulated Crazyflie 2.1 firmware: pure Python, bytes in and bytes out (no cflib).

Real cflib talks to it over ``sim://`` (in-process driver) or ``udp://`` (``cfrl sim serve``),
see :mod:`cfrl.link`.  The pieces:

- :mod:`~cfrl.firmware.board` — :class:`SimCrazyflie`: power, the radio chip's own packets
  (scan probe, cflib ``PowerSwitch`` power-cycle/reboot), the 1 kHz real-time clock
  (:mod:`~cfrl.firmware.realtime`: a thread that follows the wall clock, catches up when
  behind, never runs ahead);
- :mod:`~cfrl.firmware.firmware` — :class:`Firmware`: CRTP dispatch and the 1 kHz tick
  (physics: pybullet at 1 kHz by default; the numpy backend steps every 2 ms with two firmware
  ticks per step, its 1 kHz step costing a quarter of a core in real time; sensors, estimator,
  high-level commander, commander priority, supervisor, controller, motors, battery, logs);
- :mod:`~cfrl.firmware.params`, :mod:`~cfrl.firmware.logs` — parameter and log subsystems with
  the firmware's groups (:mod:`~cfrl.firmware.catalog`), content-based TOC CRCs, persistent
  parameters in a JSON EEPROM file (:mod:`~cfrl.firmware.eeprom`);
- :mod:`~cfrl.firmware.commander`, :mod:`~cfrl.firmware.hlc`, :mod:`~cfrl.firmware.planner`
  — streamed setpoints (stop, position, velocity world, hover, z-distance, manual, legacy
  roll/pitch/yaw-rate/thrust, notify_setpoint_stop), the priority of streamed setpoints over
  the high-level commander, take-off / land / go-to / stop as smooth 7th-order moves; the
  legacy commander's yaw modes (X, plus; carefree fails the firmware's ``ASSERT``);
- :mod:`~cfrl.firmware.cfassert` — a failed ``ASSERT`` as ``cfassert.c`` handles it: motors
  stopped, the STM32 reset with the link kept, the assert printed at the next boot, the self
  test failed (``system.selftestPassed`` 0) and no flight until a power cycle;
- :mod:`~cfrl.firmware.supervisor` — auto-arming (CF2.x), status bits, the 500 ms level-out /
  2000 ms motors-off setpoint watchdog (then locked: reboot with cflib's ``PowerSwitch`` or a
  new ``sim://`` link), emergency stop (supervisor port and localization port), tumble and
  crash detection that cut the motors;
- :mod:`~cfrl.firmware.estimator` — what the controller flies on: the *estimate*, never the
  truth.  Lighthouse: absolute position with mm noise.  Flow: a relative estimate whose x/y
  drift (velocity bias random walk, scale error), z from the ToF ranger.  ``kalman.var*``
  start large and settle after ``kalman.resetEstimation`` 1→0 (converged as cflib's examples
  test it: max−min of the last 10 samples < 0.001).  The sim-only ground truth is logged as
  group ``simTruth`` (x, y, z m; vx, vy, vz m/s; yaw deg) so a flight can show the drift;
- :mod:`~cfrl.firmware.battery` — ``pm.vbat`` sags with load and flight time, ``pm.state``.

Options (deck, faults, battery, seed, physics backend, EEPROM path, wind) are
:class:`~cfrl.firmware.options.SimOptions`, parsed from ``sim://?…`` URIs.
"""
