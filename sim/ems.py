"""Energy management: the m-code of 3.12 / A.2, line by line, and its filters (3.18).

Departures (THESIS_MAP "Known ambiguities"): ``connected`` means the clutch is
*engaged* and a gear selected; the ``soc > socUpperLimit`` branch gets the missing
``*Gr``; in neutral ``Gr = 1`` (the thesis's ratio is undefined there; with it the two
``gear == 0`` braking branches, one with and one without ``*Gr``, agree). The
disconnected traction branch divides by ``uem`` as its connected sibling does
(identical for u_em = 1).
"""

from __future__ import annotations


def make_ems(p: dict):
    """Returns ``ems(T_req, soc, gear, connected, Gr) -> (Tice, Tem, Tbrake)`` (A.2)."""
    e = p["ems"]
    maxEMTorque = float(e["maxEMTorque"])
    maxEMBrakeTorque = float(e["maxEMBrakeTorque"])
    traction = float(e["traction_factor"])
    soc_ref = float(e["SoC_ref"])
    socUpperLimit = float(e["SoC_UpperLimit"])
    uem = float(p["em"]["u_em"])

    def ems(Treq: float, soc: float, gear: int, connected: bool, Gr: float):
        if Treq < 0:
            Tice = 0.0  # braking: the engine is not asked for torque
            if soc > socUpperLimit:
                return Tice, 0.0, Treq * Gr  # THESIS_MAP: *Gr restored
            if -maxEMBrakeTorque < Treq:
                if gear == 0:
                    return Tice, 0.0, Treq * Gr
                return Tice, Treq / uem, 0.0
            if gear == 0:
                return Tice, 0.0, Treq * Gr  # Gr = 1 in neutral
            return Tice, -maxEMBrakeTorque, (Treq + maxEMBrakeTorque) * Gr
        socDiff = soc - soc_ref
        if socDiff > 0:
            if socDiff < 0.02:
                maxEMTorqueLocal = 50 * socDiff * maxEMTorque
            else:
                maxEMTorqueLocal = maxEMTorque
        elif socDiff < -0.05:
            if socDiff > -0.07:
                maxEMTorqueLocal = 50 * (socDiff + 0.05) * maxEMTorque
            else:
                maxEMTorqueLocal = -maxEMTorque
        else:
            maxEMTorqueLocal = 0.0
        if gear == 0:
            return 0.0, 0.0, 0.0
        if not connected:
            if Treq < maxEMTorqueLocal:
                return 0.0, Treq / uem, 0.0
            return 0.0, maxEMTorqueLocal, 0.0
        if Treq < traction * maxEMTorqueLocal:
            return 0.0, Treq / uem, 0.0
        Tem = traction * maxEMTorqueLocal
        return Treq - Tem * uem, Tem, 0.0

    return ems
