"""shift_control: shift controllers synthesised from a gearbox's derived modes.

What lives here, above :mod:`gearbox_models`, :mod:`codegen`, :mod:`simulator` and the
generic :mod:`controllers`:

* :mod:`shift_control.registry`: the controllers by id (``ramp``, ``pid``, ``mpc``,
  ``mimo_mpc``, ``pid_trajectory``), what each runs, their factories;
* :mod:`shift_control.tunings`: the tuned settings, read from the data files in
  ``shift_control/tunings/`` (each with its cost and how to reproduce it);
* :mod:`shift_control.phases`: shift types (POUS, PODS, PFUS, PFDS), phases and their sequences;
* :mod:`shift_control.strategy`: gear data, the shift schedule, the shift plan (oncoming,
  offgoing and staying elements from the gearbox's table) and the phase machine;
* :mod:`shift_control.ramps`: the open-loop ramp baseline;
* :mod:`shift_control.trajectory`: the planned output-torque path of the MIMO MPC;
* :mod:`shift_control.pid_shift`: the speed-phase PID and the PID shift controller;
* :mod:`shift_control.closed_loop`: the shared phase structure of the closed-loop controllers;
* :mod:`shift_control.speed_laws`: their speed-phase laws (PID, PID on a trajectory, MPC);
* :mod:`shift_control.mpc_tuning`: an MPC law's settings;
* :mod:`shift_control.prediction`: prediction models and model inversions derived from the
  shift's modes;
* :mod:`shift_control.tuning`: the cost every controller is tuned on, the search;
* :mod:`shift_control.estimation`: online estimation of the friction gain and the
  engine-torque error inside a shift;
* :mod:`shift_control.adaptation`: shift-to-shift adaptation per shift and operating point;
* :mod:`shift_control.actuator_adaptation`: the actuator's time constant, identified from a
  shift and compensated in the next;
* :mod:`shift_control.optimal_shift`: the least-heat open-loop schedule of a torque-first shift on the simulator's
  own mode functions (what a controller could reach at given limits);
* :mod:`shift_control.errors`: the error they raise.

May import :mod:`bondgraph`, :mod:`gearbox_models`, :mod:`codegen`, :mod:`simulator` and
:mod:`controllers`; never :mod:`bondshift` or :mod:`export`.
"""
