"""``stabilizer.controller`` 5 flies the Lee, with its ``ctrlLee`` parameter and log groups,
and 4 the Brescianini with its ``ctrlAtt`` parameters, as firmware 2026.08 has them
(``controller_lee.c``: ``g_self`` defaults at :46-67, PARAM_ADD at :282-317, LOG_ADD at
:320-373; ``controller.c:27-33`` the table), over raw CRTP."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from cfrl.control.lee import ForceTorqueOutput
from cfrl.firmware.cvalues import PARAM_CORE, PARAM_EXTENDED, PARAM_RONLY
from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import SimOptions

# controller_lee.c g_self and PARAM_ADD, in the C's order (CF_MASS 0.029f: platform_defaults_cf2.h)
C_PARAMS = [("KR_x", 0.007), ("KR_y", 0.007), ("KR_z", 0.008), ("KI_x", 0.03), ("KI_y", 0.03),
            ("KI_z", 0.03), ("Kw_x", 0.00115), ("Kw_y", 0.00115), ("Kw_z", 0.002),
            ("J_x", 16.571710e-6), ("J_y", 16.655602e-6), ("J_z", 29.261652e-6),
            ("Kpos_Px", 7.0), ("Kpos_Py", 7.0), ("Kpos_Pz", 7.0), ("Kpos_P_limit", 100.0),
            ("Kpos_Dx", 4.0), ("Kpos_Dy", 4.0), ("Kpos_Dz", 4.0), ("Kpos_D_limit", 100.0),
            ("Kpos_Ix", 0.0), ("Kpos_Iy", 0.0), ("Kpos_Iz", 0.0), ("Kpos_I_limit", 2.0),
            ("mass", 0.029)]
C_LOGS = ("KR_x KR_y KR_z Kw_x Kw_y Kw_z Kpos_Px Kpos_Py Kpos_Pz Kpos_Dx Kpos_Dy Kpos_Dz "
          "thrustSi torquex torquey torquez rpyx rpyy rpyz rpydx rpydy rpydz error_posx "
          "error_posy error_posz error_velx error_vely error_velz omegax omegay omegaz "
          "omegarx omegary omegarz").split()


class Rig:
    def __init__(self, tmp_path: Path) -> None:
        self.out: list[bytes] = []
        self.fw = Firmware(SimOptions(eeprom=tmp_path / "e.json"),
                           lambda raw, client: self.out.append(raw))

    def send(self, port: int, channel: int, data: bytes) -> list[bytes]:
        n = len(self.out)
        self.fw.receive(bytes((port << 4 | channel,)) + data, "me")
        return [raw for raw in self.out[n:] if raw[0] >> 4 == port]

    def ident(self, name: str) -> int:
        return self.fw.params.toc.ids[name]

    def write(self, name: str, fmt: str, value: float) -> bytes:
        (raw,) = self.send(2, 2, struct.pack("<H" + fmt, self.ident(name), value))
        return raw

    def read(self, name: str, fmt: str) -> float:
        (raw,) = self.send(2, 1, struct.pack("<H", self.ident(name)))
        assert raw[3] == 0
        return struct.unpack("<" + fmt, raw[4:4 + struct.calcsize(fmt)])[0]


def test_writing_5_flies_the_lee_and_reads_back_5(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    assert r.read("stabilizer.controller", "B") == 1
    assert r.write("stabilizer.controller", "B", 5)[-1] == 5
    assert r.read("stabilizer.controller", "B") == 5 and r.fw.stabilizer.controller == "lee"
    # nothing said: it is a controller the twin has
    assert not any("not simulated" in line for line in r.fw.console_lines)
    r.write("stabilizer.controller", "B", 2)
    assert r.read("stabilizer.controller", "B") == 2 and r.fw.stabilizer.controller == "mellinger"
    r.write("stabilizer.controller", "B", 5)
    assert r.fw.stabilizer.controller == "lee"


def test_ctrl_lee_params_have_the_c_names_types_and_defaults(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    names = [n for n in r.fw.params.toc.ids if n.startswith("ctrlLee.")]
    assert names == [f"ctrlLee.{n}" for n, _ in C_PARAMS]
    for short, default in C_PARAMS:
        spec = r.fw.params.specs[r.ident(f"ctrlLee.{short}")]
        # PARAM_ADD(PARAM_FLOAT, …): float, neither persistent, read-only nor core
        assert spec.entry.ctype.name == "float"
        assert not spec.entry.type_byte & (PARAM_CORE | PARAM_EXTENDED | PARAM_RONLY)
        assert r.read(f"ctrlLee.{short}", "f") == np.float32(default)


def test_ctrl_lee_logs_have_the_c_names(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    entries = [e for e in r.fw.logs.table.toc.entries if e.group == "ctrlLee"]
    assert [e.full_name for e in entries] == [f"ctrlLee.{n}" for n in C_LOGS]
    assert all(e.ctype.name == "float" for e in entries)


def test_a_param_write_reaches_the_lee(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    r.write("ctrlLee.KR_x", "f", 0.0123)
    assert r.fw.stabilizer.lee.params.KR_x == float(np.float32(0.0123))
    assert r.read("ctrlLee.KR_x", "f") == np.float32(0.0123)
    # the log group reads the parameters the C logs (LOG_ADD(LOG_FLOAT, KR_x, &g_self.KR.x))
    table = r.fw.logs.table
    getter = table.getters[table.toc.ids["ctrlLee.KR_x"]]
    assert getter() == float(np.float32(0.0123))


def test_legacy_members_read_the_force_torque_bytes() -> None:
    # stabilizer_types.h control_t: a union of {int16 roll@0, pitch@2, yaw@4; float thrust@8}
    # and {float thrustSi@0, torqueX@4, torqueY@8, torqueZ@12}, so stabilizer.thrust (the
    # legacy thrust) reads torqueY on a drone flying the Lee
    o = ForceTorqueOutput(0.3, 1e-4, -2e-4, 5e-5)
    raw = struct.pack("<ffff", 0.3, 1e-4, -2e-4, 5e-5)
    assert o.thrust == -2e-4
    assert (o.roll, o.pitch, o.yaw) == struct.unpack("<hhh", raw[:6])


# controller_brescianini.c: the statics at :54-81, PARAM_ADD (group ctrlAtt) at :412-428
C_BRESCIANINI_PARAMS = [("tau_xy", 0.3), ("zeta_xy", 0.85), ("tau_z", 0.3), ("zeta_z", 0.85),
                        ("tau_rp", 0.25), ("mixing_factor", 1.0), ("coll_fairness", 0.25)]


def test_writing_4_flies_the_brescianini_with_its_ctrl_att_params(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    assert r.write("stabilizer.controller", "B", 4)[-1] == 4
    assert r.read("stabilizer.controller", "B") == 4 and r.fw.stabilizer.controller == "brescianini"
    names = [n for n in r.fw.params.toc.ids if n.startswith("ctrlAtt.")]
    assert names == [f"ctrlAtt.{n}" for n, _ in C_BRESCIANINI_PARAMS]
    for short, default in C_BRESCIANINI_PARAMS:
        spec = r.fw.params.specs[r.ident(f"ctrlAtt.{short}")]
        assert spec.entry.ctype.name == "float"
        assert not spec.entry.type_byte & (PARAM_CORE | PARAM_EXTENDED | PARAM_RONLY)
        assert r.read(f"ctrlAtt.{short}", "f") == np.float32(default)
    r.write("ctrlAtt.tau_rp", "f", 0.2)
    assert r.fw.stabilizer.brescianini.params.tau_rp == float(np.float32(0.2))
