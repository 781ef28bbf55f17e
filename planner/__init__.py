"""wspc-planner: plan and check robot motion under SoftMC WorkSpace areas.

Data flows one way: cell file + XML -> WorkspaceSet -> route graph -> route -> verified route
-> program. Units are mm and degrees everywhere outside the Pinocchio adapter.

The package is layered; a layer imports only the layers before it (tests/test_layers.py):
``model`` -> ``io`` -> ``rules`` -> ``routing`` -> ``robot`` -> ``requests`` -> faces
(``plot``, ``batch``, ``cli``). ``graphs/`` is a separate networkx layer that never imports
``planner``. This module is the small public API (``answer(request)`` is the request layer every
face uses: the CLI's ``--json`` object is ``answer(...).to_json()``); names are imported when first used, so
``import planner`` stays cheap (Pinocchio, FCL and OMPL load only with the robot layer).
"""
from __future__ import annotations

__version__ = "0.1.0"

#: public name -> module that defines it
_API = {
    "WspcError": "planner.model.errors",
    "Cell": "planner.model.cell",
    "WorkspaceSet": "planner.model.workspace",
    "load_cell": "planner.rules.validation",
    "read_cell": "planner.rules.validation",
    "parse_xml": "planner.rules.validation",
    "validate": "planner.rules.validation",
    "CheckResult": "planner.rules.checker",
    "RouteOptions": "planner.routing.router",
    "Route": "planner.routing.route",
    "NoRoute": "planner.routing.route",
    "plan_route": "planner.routing.router",
    "emit_program": "planner.routing.program",
    "VerifyOptions": "planner.robot.context",
    "plan_verified_route": "planner.robot.verified_route",
    "plan_recovery": "planner.robot.recovery",
    "answer": "planner.requests",
    "Answer": "planner.requests",
    "ValidateRequest": "planner.requests",
    "CheckRequest": "planner.requests",
    "RouteRequest": "planner.requests",
    "RecoverRequest": "planner.requests",
    "GraphRequest": "planner.requests",
}
__all__ = sorted([*_API, "check_program"])


def check_program(cell, program, *, start_pose=None, start_joints=None, kinematics=None, **kw):
    """Replay an MC-Basic program against a cell (``planner.rules.checker.check_program``); with
    ``start_joints`` and no ``kinematics``, the cell's robot model is loaded for them."""
    from planner.rules.checker import check_program as _check

    if start_joints is not None and kinematics is None:
        from planner.model.cell import Cell
        from planner.robot.context import kinematics_for_cell

        kinematics = kinematics_for_cell(cell if isinstance(cell, Cell) else Cell(cell))
    return _check(cell, program, start_pose=start_pose, start_joints=start_joints,
                  kinematics=kinematics, **kw)


def __getattr__(name: str):
    if name in _API:
        import importlib

        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'planner' has no attribute {name!r}")
