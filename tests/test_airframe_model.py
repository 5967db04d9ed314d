"""The flight software's own airframe model (AP_*), separate from the world's truth (SIM_*)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from autopilot.control.base import Airframe
from autopilot.params import PARAMS_BY_NAME, ParamStore

ROOT = Path(__file__).resolve().parent.parent
BELIEVED = {"AP_MASS": "SIM_MASS", "AP_ARM_L": "SIM_ARM_L", "AP_KF": "SIM_KF", "AP_KM": "SIM_KM",
            "AP_IXX": "SIM_IXX", "AP_IYY": "SIM_IYY", "AP_IZZ": "SIM_IZZ", "AP_MU_X": "SIM_MU_X",
            "AP_MU_Y": "SIM_MU_Y", "AP_MU_Z": "SIM_MU_Z", "AP_MOT_TAU": "SIM_MOT_TAU",
            "AP_MOT_WMAX": "SIM_MOT_WMAX", "AP_MOT_WMIN": "SIM_MOT_WMIN", "AP_GRAVITY": "SIM_GRAVITY"}


def test_believed_airframe_defaults_equal_the_world_and_never_follow_it():
    for ap, sim in BELIEVED.items():
        assert PARAMS_BY_NAME[ap].default == PARAMS_BY_NAME[sim].default, ap
    truth = {sim: PARAMS_BY_NAME[sim].default * 1.3 for sim in BELIEVED.values()}
    assert Airframe.from_params(ParamStore(truth)) == Airframe.from_params(ParamStore())
    af = Airframe.from_params(ParamStore({"AP_MASS": 1.95}))
    assert af.mass_kg == 1.95


def test_heavier_than_believed_still_flies_the_paper_mission_and_lands_on_p5(tmp_path):
    out = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "fly", "missions/paper_table1.plan", "--param",
                        "SIM_MASS=1.95", "--metrics", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    m = json.loads(out.read_text())
    assert m["landed"] and m["final_position_error_m"] < 1.0
    assert m["u1_mean_n"] > 1.5 * 9.81  # it carried the real 1.95 kg, not the 1.5 kg it believes
