"""Flight operations over cflib (with ``cfrl.link``, the only part that imports cflib).

- :mod:`~cfrl.flight.connection`: connect with timeouts, the ``sim://`` deck option, scan.
- :mod:`~cfrl.flight.paramio`: blocking parameter reads/writes and EEPROM calls.
- :mod:`~cfrl.flight.params`: gain sets — pull, diff, verified push with restore, reset, export.
- :mod:`~cfrl.flight.streams`: telemetry log blocks, converted to SI at the boundary.
- :mod:`~cfrl.flight.preflight`: battery, deck, controller, estimator reset and convergence.
- :mod:`~cfrl.flight.safety`: link, geofence, tilt and Ctrl-C rules.
- :mod:`~cfrl.flight.session`: takeoff, streamed setpoints, landing; lands or stops on any error.
- :mod:`~cfrl.flight.shaping`: velocity/acceleration feed-forward through position setpoints.
- :mod:`~cfrl.flight.trajectory`: helix and step test flights and their metrics.
- :mod:`~cfrl.flight.policy_loop`: a learned hover policy flown from the host at 50 Hz.
"""
