"""The planner's warm-up compiles every kernel a real plan calls, with the same types."""

from __future__ import annotations

import json
import subprocess
import sys

SCRIPT = """
import json
from lcgp_gtsam.estimation import fim_kernel, lc_kernel
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.planning.registry import get_planner
from lcgp_gtsam.planning.roadmap_search import sweep_kernel
from lcgp_gtsam.planning.warmup import warm_up

def signatures():
    out = {}
    for module in (lc_kernel, fim_kernel, sweep_kernel):
        for name in dir(module):
            kernel = getattr(module, name)
            if hasattr(kernel, "signatures"):
                out[module.__name__ + "." + name] = sorted(map(str, kernel.signatures))
    return out

before = signatures()
warm_up()
warmed = signatures()
spec = get_planner("lcgp")
result = spec.function(load_scenario("case1"), **spec.resolve({}))
print(json.dumps({"before": before, "warmed": warmed, "after": signatures(),
                  "success": bool(result.success)}))
"""


def test_a_paper_plan_after_the_warm_up_compiles_nothing_new():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=600
    )
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["success"]
    assert not any(seen["before"].values())  # a fresh process: nothing compiled or loaded yet
    compiled = {name for name, sigs in seen["warmed"].items() if sigs}
    assert {"lcgp_gtsam.estimation.lc_kernel.e_check"} <= compiled
    assert {n for n in compiled if "sweep_kernel.layer" in n} == {
        "lcgp_gtsam.planning.roadmap_search.sweep_kernel.layer_advance",
        "lcgp_gtsam.planning.roadmap_search.sweep_kernel.layer_candidates",
    }
    assert seen["after"] == seen["warmed"]  # case 1 used only what the warm-up compiled
