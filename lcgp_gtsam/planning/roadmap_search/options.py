"""The roadmap planners' options, declared once: the specs LCGP's and A*'s registrations
(``specs.py``) list, and the planner (``planner.py``) checks its arguments against."""

from __future__ import annotations

from lcgp_gtsam.planning.registry import OptionSpec
from lcgp_gtsam.planning.roadmap_search.sipp import OBJECTIVES

#: The exact (node, t) searches: the vectorized time sweep and A* on safe intervals.
SEARCHES = ("sweep", "sipp")

#: Largest ``anchor_release`` (timesteps the anchors are held), the option's ``maximum``.
MAX_ANCHOR_RELEASE = 10_000


def search_option(default: str) -> OptionSpec:
    """The ``search`` option with the planner's own default."""
    return OptionSpec(
        "search",
        str,
        default,
        SEARCHES,
        help="the exact (node, t) search: a vectorized time sweep or A* on safe intervals "
        "(SIPP); the same optimal costs",
    )


OBJECTIVE = OptionSpec(
    "objective",
    str,
    "distance",
    OBJECTIVES,
    help="lexicographic cost: distance travelled then arrival time, or the reverse",
)

ANCHOR_RELEASE = OptionSpec(
    "anchor_release",
    int,
    "auto",
    help="hold the anchors at their starts for k timesteps so the network forms around "
    "them; 'auto': one sensing radius of travel; 0: the paper's free anchors",
    keywords=("auto",),
    minimum=0,
    # every held timestep is a layer of the time sweep: a larger value only exhausts memory
    maximum=MAX_ANCHOR_RELEASE,
)

#: LCGP's bound options: a number replaces the scenario's bound, "max" searches for the largest
#: one within the distance budget (``planning.max_guarantee``).
BOUND_OPTIONS: tuple[OptionSpec, ...] = (
    OptionSpec(
        "e_bound",
        float,
        None,
        help="E-optimality bound beta (lambda_min(F) >= beta): a number replaces the "
        "scenario's constraints.e_bound; 'max': the largest bound LCGP meets within "
        "distance_budget; None: the scenario's",
        keywords=("max",),
        nullable=True,
    ),
    OptionSpec(
        "a_bound",
        float,
        None,
        help="A-optimality bound alpha (-trace(F^-1) >= alpha, so <= 0): a number replaces "
        "the scenario's constraints.a_bound; 'max': the largest alpha LCGP meets within "
        "distance_budget (with e_bound 'max' too: E first, then A at the E bound reached); "
        "None: the scenario's",
        keywords=("max",),
        nullable=True,
    ),
    OptionSpec(
        "distance_budget",
        float,
        1.10,
        help="with a 'max' bound or risk 'min': the mean path length may be at most this "
        "times that of prioritized A* on the same roadmap; None: unlimited",
        nullable=True,
        minimum=1.0,
    ),
    OptionSpec(
        "bound_tolerance",
        float,
        0.1,
        help="with a 'max' bound: stop when the bracket of the largest bound is narrower "
        "than this fraction of its upper end",
        above=0.0,
        maximum=1.0,
    ),
)

#: A*'s distance budget: only used by risk 'min' (LCGP's is among its bound options).
RISK_BUDGET = OptionSpec(
    "distance_budget",
    float,
    1.10,
    help="with risk 'min': the mean path length may be at most this times that of plain "
    "prioritized A* on the same roadmap; None: unlimited",
    nullable=True,
    minimum=1.0,
)
