"""FMI interface of the ``SeaPlantBridge`` FMU, derived from ``SEA_PLANT``.

The bridge has *exactly* SeaPlant's rows first, in the same order (so every
value reference, name, unit, causality, variability and type of SeaPlant is the
same in the bridge: swapping the two FMUs in a scenario is one path), then its
own parameters and diagnostics appended. SeaPlant's parameters are kept so a
scenario that sets them still loads; the bridge does not use them, the rig's
own values apply (their descriptions say so). Pure data, like
:mod:`sea_fmu.interface`.
"""

from __future__ import annotations

from dataclasses import replace

from sea_fmu.interface import MODEL_INFO, SEA_PLANT, Variable

__all__ = ["BRIDGE_MODEL", "SEA_PLANT_BRIDGE", "BRIDGE_INFO", "BRIDGE_OWN"]

BRIDGE_MODEL = "SeaPlantBridge"

_IGNORED = " (ignored by the bridge: the rig's own value applies)"


def _mark_ignored(v: Variable) -> Variable:
    if v.causality != "parameter":
        return v
    text, _, unit = v.description.rpartition(" [")
    return replace(v, description=f"{text}{_IGNORED} [{unit}")


#: The bridge's own variables, appended after SeaPlant's rows.
BRIDGE_OWN: tuple[Variable, ...] = (
    Variable("host", "parameter", "fixed", "String", "127.0.0.1", None,
             "Address of the rig (IPv4 address or host name) [1]"),
    Variable("port", "parameter", "fixed", "Integer", 50007, None,
             "UDP port of the rig, 1..65535 [1]"),
    Variable("timeout", "parameter", "fixed", "Real", 0.1, "s",
             "Time to wait for the reply of one step [s]"),
    Variable("max_missed", "parameter", "fixed", "Integer", 3, None,
             "Steps in a row without a reply that stop the run (omega_d = 0 sent, "
             "doStep fails); fewer are tolerated and hold the last outputs [1]"),
    Variable("replies_missed", "local", "discrete", "Integer", 0, None,
             "Steps whose reply did not come within the timeout [1]"),
    Variable("replies_late", "local", "discrete", "Integer", 0, None,
             "Replies that came after their step timed out (discarded) [1]"),
    Variable("rig_status", "local", "discrete", "Integer", 0, None,
             "Status word of the last reply: 0 ok, bit 0 stopped, bit 1 replay, "
             "bit 2 time gap, bit 3 bad input [1]"),
)

#: SeaPlantBridge: SeaPlant's table (parameters marked unused) + BRIDGE_OWN.
SEA_PLANT_BRIDGE: tuple[Variable, ...] = (*(_mark_ignored(v) for v in SEA_PLANT), *BRIDGE_OWN)

#: (description, default experiment) of the bridge, as in interface.MODEL_INFO.
BRIDGE_INFO: tuple[str, tuple[float, float]] = (
    "Hardware-in-the-loop bridge with SeaPlant's inputs and outputs: one UDP datagram "
    "exchange per step with a rig (sea_fmu.hil protocol)", MODEL_INFO["SeaPlant"][1])
