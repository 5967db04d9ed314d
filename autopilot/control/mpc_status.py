"""The compiled MPC step's solve status codes and the texts the log internals carry (no numba: the log writer
process reads a compiled stretch's rows with them, autopilot/control/mpc_compiled.py solves with them)."""

from __future__ import annotations

NO_SOLVE, SOLVED_EXACT, SOLVED_ACTIVE, FAILED_INFEASIBLE, FAILED_MAX_ITER = 0, 1, 2, -1, -2
STATUS_TEXT = {SOLVED_EXACT: "solved", SOLVED_ACTIVE: "solved", FAILED_INFEASIBLE: "primal infeasible",
               FAILED_MAX_ITER: "maximum iterations reached"}
OVER_BUDGET = 99  # a valid solution past the wall-time budget (AdaptivePidMpc's "over budget")
_CODE_TEXT = {NO_SOLVE: "idle", OVER_BUDGET: "over budget", **STATUS_TEXT}
_TEXT_CODE = {"idle": NO_SOLVE, "over budget": OVER_BUDGET, "solved": SOLVED_EXACT,
              "primal infeasible": FAILED_INFEASIBLE, "maximum iterations reached": FAILED_MAX_ITER}


def status_code(text: str) -> int:
    """The code of a solve status as the log internals say it (AdaptivePidMpc._last["status"])."""
    return _TEXT_CODE[text]


def status_text(code: float) -> str:
    """The log internals' status of a code (status_code's inverse; both solved codes say "solved")."""
    return _CODE_TEXT[int(code)]
