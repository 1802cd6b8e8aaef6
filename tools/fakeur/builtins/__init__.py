"""The built-ins' implementations, one module per module of the e-Series Script Manual.

- ``motion``: moves, servo and speed control, stops, force/freedrive/teach modes,
  path offsets, optimove, direct torque, Remote TCP; ``conveyor``: its conveyor
  tracking and encoders;
- ``internals``: strings, robot state, kinematics and dynamics, time, messages,
  payload and sensors;
- ``urmath``: maths, lists, pose maths, matrices, ``wrench_trans``;
- the manual's interfaces module in four: ``signals`` (digital and analog I/O, flags,
  the tool's voltage and communication, Euromap 67), ``rtde`` (RTDE registers, the
  watchdog, ``get_rtde_value``), ``modbus`` (the Modbus server's registers and the
  client's signals), ``sockets`` (sockets, socket variables, XML-RPC, the primary
  client's requests);
- ``io``: the I/O configuration (analog domains, input actions, run-state outputs).

Each registers its functions with ``registry.implements``; importing this package
imports them all and checks that every entry of ``urscript.signatures.BUILTINS`` has an
implementation. A module declares the state its built-ins keep for one run
(``registry.declares_state``); the interpreter creates it once per run. ``common``
holds the helpers more than one module uses.
"""

from __future__ import annotations

from tools.fakeur.builtins import (  # noqa: F401
    conveyor,
    internals,
    io,
    modbus,
    motion,
    rtde,
    signals,
    sockets,
    urmath,
)
from tools.fakeur.builtins.registry import IMPLEMENTATIONS, STATE_FACTORIES
from tools.fakeur.errors import FakeURError
from urscript.signatures import BUILTINS

__all__ = ["IMPLEMENTATIONS", "STATE_FACTORIES"]

_missing = sorted(set(BUILTINS) - set(IMPLEMENTATIONS))
if _missing:  # pragma: no cover - a new table entry without an implementation
    raise FakeURError(f"built-ins without an implementation: {', '.join(_missing)}")
