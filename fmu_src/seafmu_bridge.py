"""SeaPlantBridge FMU: SeaPlant's inputs and outputs, served by a rig over UDP.

Variables: ``sea_fmu.core.interface.SEA_PLANT_BRIDGE`` (SeaPlant's rows with the
same value references, then ``host``, ``port``, ``timeout``, ``max_missed``,
``key_file`` and diagnostic locals). Leaving initialisation mode reads the key
file (if any), opens the socket and sends a HELLO: the outputs at the start
time are the rig's, and the rig's session id is kept. Each ``doStep(t, h)``
sends the inputs held over ``[t, t + h]`` and waits for the rig's measurement
at ``t + h`` (protocol version 2: :mod:`sea_fmu.hil.protocol`).

* A non-finite input (or ``h`` above the protocol's ``H_MAX``) discards that
  ``doStep`` with the input and the time named; nothing is sent and the
  instance is unchanged (the step may be retried with other inputs).
* A reply missed is tolerated (outputs held, a warning logged) below
  ``max_missed`` in a row; at ``max_missed`` the bridge sends ``omega_d = 0``
  (STOP), logs the reason and every later ``doStep`` fails.
* Link statistics, updated every step (locals, recordable): ``link_requests``,
  ``replies_missed``, ``replies_lost``, ``replies_late``, ``replies_duplicate``,
  ``replies_rejected`` (corrupted or foreign datagrams) and ``rtt_last`` [s].
* A reply with the rig's stopped, time gap, bad input or not-stepped bit, or
  whose time is not ``t + h``, fails the step the same way (STOP sent, reason
  logged with the bits).
* ``timeout`` (at most 30 s) and ``max_missed`` (at most 1000) are checked by
  :func:`sea_fmu.hil.bridge.check_settings` when the FMU leaves initialisation
  (a scenario's checks use the same function); a bad value fails the
  initialisation naming it.
* The wait for a reply (and for the HELLO's) is made of slices of at most 0.1 s;
  when the host's run has a deferred SIGINT or SIGTERM pending, it ends at once:
  STOP sent, the step (or the initialisation) fails with the reason, and the
  host's run stops as interrupted (``sea-fmu`` exits 130 or 143).

There is no physics here and the FMU state cannot be rolled back (a rig
cannot be).
"""

from __future__ import annotations

import contextlib

from pythonfmu.enums import Fmi2Status
from seafmu_slave_base import SeaSlaveBase

from sea_fmu.hil.bridge import BridgeClient
from sea_fmu.hil.protocol import BridgeInputError, HilError, load_key


class SeaPlantBridge(SeaSlaveBase):
    """Hardware-in-the-loop stand-in for SeaPlant (FMI 2.0 co-simulation)."""

    MODEL = "SeaPlantBridge"

    # ------------------------------------------------------------ life cycle
    def _build(self) -> None:
        v = self._v
        key = load_key(v["key_file"]) if v["key_file"] else None
        self._core = BridgeClient(host=v["host"], port=v["port"], timeout=v["timeout"],
                                  max_missed=v["max_missed"], key=key)

    def exit_initialization_mode(self):
        super().exit_initialization_mode()
        if not self._initialized:
            return
        try:
            self._publish(self._core.hello())
        except HilError as exc:
            self._fail(f"cannot start the HIL session: {exc}")

    def terminate(self):
        super().terminate()
        if self._core is not None:
            with contextlib.suppress(Exception):
                self._core.stop(self.time())
                self._core.close()

    def _publish(self, reply) -> None:
        v = self._v
        v.update(reply.values)
        v["rig_status"] = int(reply.status)
        self._publish_stats()

    def _publish_stats(self) -> None:
        v, stats = self._v, self._core.stats
        v["replies_missed"] = stats.missed
        v["replies_late"] = stats.late
        v["replies_rejected"] = stats.rejected
        v["link_requests"] = stats.sent
        v["replies_lost"] = stats.lost
        v["replies_duplicate"] = stats.duplicates
        v["rtt_last"] = stats.rtt_last

    def _step(self, t: float, h: float) -> None:
        v = self._v
        client = self._core
        try:
            reply = client.exchange(t, h, v["omega_d"], v["phi_L_in"], v["tau_h"])
        except BridgeInputError:
            raise  # SeaSlaveBase.do_step: discarded, logged, the instance unchanged
        except HilError as exc:
            self._publish_stats()
            v["rig_status"] = int(client.last_status)
            self._fail(f"doStep at t = {t!r} s: {exc}")
            return
        if reply is None:
            self._publish_stats()
            self._log(f"no reply from the rig for the step at t = {t!r} s "
                      f"({client.stats.in_a_row} in a row, max_missed = {client.max_missed}); "
                      "outputs held", Fmi2Status.warning)
            return
        self._publish(reply)

    def do_step(self, current_time: float, step_size: float) -> bool:
        ok = super().do_step(current_time, step_size)
        return ok and self._error is None

    def _core_state(self):
        raise HilError("the state of a hardware rig cannot be saved or restored")

    def _set_core_state(self, state) -> None:
        raise HilError("the state of a hardware rig cannot be saved or restored")
