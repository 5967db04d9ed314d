"""A batch of seeds flown in one process equals the same seeds flown one at a time (a flight is a pure
function of its inputs); a flight that raises is recorded and the batch goes on."""

from __future__ import annotations

import pytest
from campaign_helpers import write_short_plan

from sitl.campaign_batch import FlightSpec, deterministic_view, fly_batch, fly_single


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    return str(write_short_plan(tmp_path_factory.mktemp("plan") / "short.plan"))


@pytest.mark.parametrize("controller, seeds", [("pid", [3, 1, 2]), ("pid-mpc", [2, 1])])
def test_batch_equals_single_flights(short_plan, controller, seeds):
    spec = FlightSpec(plan=short_plan, wind="table3", controller=controller)
    batch = fly_batch(spec, seeds)
    assert [r["seed"] for r in batch] == seeds
    for rec in batch:
        assert "error" not in rec, rec
        single = fly_single(spec, rec["seed"])
        # every field but the wall-clock ones (campaign_batch.WALL_FIELDS), exactly: same arithmetic, same order
        assert deterministic_view(rec["metrics"]) == deterministic_view(single)
        assert rec["metrics"]["seed"] == rec["seed"] and rec["metrics"]["landed"]
    # the seeds do fly different flights (table3 is random per seed), so the equality above is not vacuous
    assert batch[0]["metrics"]["deviation_m"] != batch[1]["metrics"]["deviation_m"]


def test_failed_flight_is_recorded_and_the_batch_goes_on(short_plan):
    spec = FlightSpec(plan=short_plan, wind="none", controller="pid")

    def fly(spec, seed):
        if seed == 2:
            raise ValueError("rotor 3 fell off\nsecond line")
        return fly_single(spec, seed)

    recs = fly_batch(spec, [1, 2, 3], fly=fly)
    assert [r["seed"] for r in recs] == [1, 2, 3]
    assert recs[1] == {"seed": 2, "error": {"type": "ValueError", "message": "rotor 3 fell off"}}
    assert recs[0]["metrics"]["landed"] and recs[2]["metrics"]["landed"]
