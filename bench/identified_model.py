"""Models from the identification alone (no simulation fit): ``nanobench-cf21-id`` and
``nanobench-cf21-fw``.

From the five shared flights (:mod:`cfrl.realdata.identify`, as ``bench/sim_effects.py``
reports them), each the median over the flights of a per-flight fit over the manoeuvre:

- ``nanobench-cf21-id``: the battery and (quadratic, pre-2025.09 firmware) compensation
  effects on; the linear drag k; the thrust map scaled so that the model hovers at each
  flight's mean logged motor command at its mean battery voltage (the rotor speed of the CF2X
  map at P·V/4.2 equal to the hover speed).
- ``nanobench-cf21-fw``: the firmware the flights ran (2025.12.1): its cubic compensation and
  Bitcraze's thrust-stand curve as the rotors' thrust against motor voltage, scaled by the k
  fitted to the flights' specific thrust (:func:`~cfrl.realdata.identify.thrust_curve_fit`);
  the same drag k; the CF2X airframe otherwise.

Written to ``policies/models/``.

Run: .venv/bin/python bench/identified_model.py
"""

from __future__ import annotations

import numpy as np

from cfrl.model import DEFAULT_MODEL
from cfrl.realdata import SHARED_FLIGHTS, judged_window, load_flight, shared_flight
from cfrl.realdata import identify as ident
from cfrl.sim.aero import AeroOptions
from cfrl.sim.calibrate import model_for
from cfrl.sim.effects import Effects
from cfrl.sim.models import SHIPPED_DIR, save_model

NAME = "nanobench-cf21-id"
NAME_FW = "nanobench-cf21-fw"


def main() -> None:
    m0 = DEFAULT_MODEL
    scales, ks, curve_ks, rows, fw_rows = [], [], [], {}, {}
    for n in SHARED_FLIGHTS:
        f = load_flight(shared_flight(n))
        w = judged_window(f).mask
        p, v = float(f.motors[w].mean()), float(f.vbat[w].mean())
        s = m0.hover_rpm / (m0.pwm2rpm_scale * p * v / ident.V_REF + m0.pwm2rpm_const)
        k = ident.drag_fit(f, w).k
        tc = ident.thrust_curve_fit(f, w)
        scales.append(s)
        ks.append(k)
        curve_ks.append(tc.k(m0.mass))
        rows[f.name] = {"mean_pwm": p, "mean_vbat": v, "thrust_map_scale": s, "drag_k": k}
        fw_rows[f.name] = {"thrust_curve_k": tc.k(m0.mass), "r2": tc.r2, "lag_s": tc.lag_s, "drag_k": k}
    values = {"thrust_map_scale": float(np.median(scales)), "drag_k": float(np.median(ks))}
    eff = Effects(battery=True, compensation=True, drag_k=values["drag_k"])
    info = {"base": "cf2x", "fitted": values, "params": list(values), "controller": ["mellinger", "pid"],
            "how": "identified from the data alone (bench/identified_model.py): median over the "
                   "five shared flights", "flights": rows}
    path = save_model(NAME, model_for({"thrust_map_scale": values["thrust_map_scale"]}), AeroOptions(),
                      info, root=SHIPPED_DIR.parent, force=True, effects=eff)
    print(values, path)
    fw_values = {"thrust_curve_k": float(np.median(curve_ks)), "drag_k": values["drag_k"]}
    fw_eff = Effects(battery=True, compensation=True, compensation_curve="cubic",
                     thrust_curve_k=fw_values["thrust_curve_k"], drag_k=fw_values["drag_k"])
    fw_info = {"base": "cf2x", "fitted": fw_values, "params": list(fw_values),
               "controller": ["mellinger", "pid"], "firmware": "2025.12.1 (the flights' metadata)",
               "how": "identified from the data alone (bench/identified_model.py): the firmware's "
                      "cubic battery compensation and thrust-stand curve (CF2.1+ propellers), the "
                      "curve's scale and the drag the median over the five shared flights",
               "flights": fw_rows}
    path = save_model(NAME_FW, m0, AeroOptions(), fw_info, root=SHIPPED_DIR.parent, force=True,
                      effects=fw_eff)
    print(fw_values, path)


if __name__ == "__main__":
    main()
