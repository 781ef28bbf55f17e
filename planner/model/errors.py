"""One exception family for every bad input, each with a stable numeric code.

The codes are ours (the controller's own MC error numbers are not public). They are grouped by
where the bad input came from, and every one is listed, with its meaning, in ``CODES`` — the
README's error table is generated from it (``python -m planner.model.errors``), so the two cannot drift.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

__all__ = ["CODES", "Code", "WspcError", "error_table_markdown"]

#: code -> (short name, meaning). Ranges: 1xx reading a file, 2xx workspace-set rules of the spec,
#: 3xx cell file, 4xx MC-Basic programs and locations, 5xx routing, 6xx robot model and checks,
#: 7xx batch jobs, 8xx the command line and requests.
CODES: dict[int, tuple[str, str]] = {
    100: ("file-unreadable", "the file does not exist or cannot be read"),
    101: ("file-too-large", "the file is larger than the size limit (default 16 MiB)"),
    102: ("not-text", "the file is not UTF-8 text (binary data, NUL bytes, bad encoding)"),
    103: ("xml-malformed", "the XML is not well formed (syntax error, truncated file)"),
    104: ("xml-forbidden", "the XML uses a DTD, entities or external references (refused for safety)"),
    105: ("xml-unknown-element", "an element the workspace format does not define"),
    106: ("xml-missing-attribute", "a required attribute or element is missing"),
    107: ("xml-bad-number", "an attribute that must be a number is not one"),
    108: ("xml-unknown-attribute", "an attribute the workspace format does not define"),
    109: ("xml-duplicate-attribute", "the same attribute is given twice on one element"),
    110: ("xml-duplicate-element", "an element that may appear once appears more than once"),
    111: ("xml-bad-root", "the root element is not <workspace_set>"),
    112: ("not-regular-file", "the path is a FIFO, device or socket, not a regular file (a directory is E100)"),
    113: ("path-loop", "the path is a symbolic-link loop (or a chain of links too long to follow)"),
    114: ("bad-path", "the path is empty or holds a NUL byte"),
    115: ("output-is-input", "the output target is one of the command's own input files"),
    116: ("bad-output-suffix", "the output file's suffix names no format the command can write"),
    118: ("bad-number", "a number is not ASCII digits, is not finite, or is outside the controller's range"),
    119: ("urdf-too-large", "the URDF has more links, joints or depth than the limit, or is too big"),
    120: ("urdf-bad-limits", "a URDF joint's lower limit is above its upper limit (or not a number)"),
    121: ("urdf-missing-mesh", "a mesh the URDF names does not exist or is not a regular file"),
    201: ("too-many-workspaces", "rule 1: more than 16 workspaces in one set"),
    202: ("bad-index", "rule 2: a workspace number is not a positive integer 1, 2, 3, ..."),
    203: ("duplicate-index", "rule 2: two workspaces share a number"),
    204: ("not-finite", "a number is NaN or infinite (or too large to be a coordinate)"),
    205: ("bad-dimension", "a workspace dimension is not positive"),
    206: ("point-off-surface", "rule 10: an entry or exit point does not lie on its workspace's surface"),
    207: ("unknown-linked-workspace", "rule 8: ws_num names no workspace of the set"),
    208: ("self-link", "rule 8: ws_num names the point's own workspace"),
    209: ("duplicate-exit", "rule 12: more than one exit point for one ordered pair of workspaces"),
    210: ("duplicate-entry", "rule 12: more than one entry point for one ordered pair of workspaces"),
    211: ("exit-without-entry", "rule 8: exit i->j has no matching entry point of j from i"),
    212: ("entry-without-exit", "rule 8: entry of j from i has no matching exit point of i to j"),
    213: ("bad-tolerance", "rule 11: the tolerance radius is not positive"),
    214: ("empty-set", "the workspace set has no workspace"),
    215: ("bad-ws-num", "ws_num is not a positive integer"),
    301: ("cell-malformed", "the cell file is not valid TOML"),
    302: ("cell-unknown-key", "a key the cell format does not define"),
    303: ("cell-bad-value", "a cell value has the wrong type, shape or range"),
    304: ("cell-missing-key", "a required cell key is missing"),
    305: ("bad-euler-convention", "the Euler convention is not one of the supported names"),
    306: ("bad-obstacle", "an obstacle has an unknown shape, bad size or bad pose"),
    401: ("program-syntax", "a program line is not valid MC-Basic syntax"),
    402: ("program-unknown-statement", "a statement the checker does not know (reported, never skipped)"),
    403: ("program-unknown-robot", "a motion or call names a robot the cell does not have"),
    404: ("program-bad-workspace", "a WSPC_* call names a workspace number out of range"),
    405: ("bad-location", "a location is not #{x,y,z,yaw,pitch,roll} with six numbers"),
    406: ("location-not-finite", "a location holds NaN or infinity"),
    407: ("program-too-large", "the program has more lines than the limit"),
    408: ("bad-joints", "a joint vector has the wrong length or a non-finite value"),
    409: ("program-structure", "Program/End Program or Attach/Detach are missing or unbalanced"),
    410: ("robot-enabled", "rule 4: the workspace set cannot be changed while the robot is enabled"),
    412: ("no-robot-model", "joints were given (or a check needs them) but there is no robot model"),
    501: ("start-outside", "the start is not inside any active workspace (nor at an exit point)"),
    502: ("goal-outside", "the goal is not inside any active workspace"),
    503: ("unknown-workspace", "a workspace number given to the router does not exist"),
    504: ("bad-route-option", "a routing option is out of range"),
    505: ("unknown-point", "a teach point name that the cell's [points] table does not define"),
    601: ("urdf-load", "the robot's URDF cannot be found or loaded"),
    602: ("unknown-frame", "the tool frame does not exist in the robot model"),
    603: ("start-in-collision", "the start configuration collides with the cell"),
    604: ("unreachable", "the robot cannot reach a pose (inverse kinematics found no solution)"),
    605: ("base-in-collision", "an obstacle is within the margin of a link fixed to the robot's base (no motion can clear it)"),
    701: ("batch-bad-job", "a batch job line is not a valid job"),
    702: ("batch-worker-crash", "the worker running the job died"),
    703: ("batch-engine", "the batch engine cannot start or reach its cluster"),
    704: ("batch-locked", "another batch is writing the same results file"),
    705: ("batch-same-file", "the jobs file and the results file are the same file (or hard links)"),
    706: ("batch-job-timeout", "a job ran longer than the per-job time limit and was stopped"),
    707: ("batch-job-memory", "a job used more memory than the per-job limit and was stopped"),
    708: ("batch-disk-full", "no space left for the results file; the results written so far are intact"),
    801: ("usage", "the command line is wrong: an unknown command or option, a missing or bad value"),
    802: ("conflicting-options", "two options that exclude each other were both given"),
    803: ("output-not-here", "an output that cannot go where asked (binary data to a terminal, a file-only output to -)"),
    804: ("not-available", "a feature whose module is not installed or not built yet"),
}


#: The codes by name: ``Code.POINT_OFF_SURFACE == 206``. Raise with the name, so that a reader
#: sees which rule a ``raise`` stands for; the number is what users see and what stays stable.
Code = IntEnum("Code", {name.upper().replace("-", "_"): code for code, (name, _) in CODES.items()})


@dataclass(eq=False)
class WspcError(Exception):
    """A bad input, with its code and where it came from.

    ``str(err)`` is the one-line form the CLI prints:
    ``E206: workspace 2 exit point to 3 ... (configs/cell.xml:14)``.
    """

    code: int
    message: str
    file: str | None = None
    line: int | None = None
    workspace: int | None = None
    point: str | None = None

    def __post_init__(self) -> None:
        if self.code not in CODES:
            raise ValueError(f"undeclared error code {self.code}")
        super().__init__(str(self))

    @property
    def name(self) -> str:
        return CODES[self.code][0]

    def where(self) -> str:
        if self.file is None:
            return "" if self.line is None else f"line {self.line}"
        return self.file if self.line is None else f"{self.file}:{self.line}"

    def __str__(self) -> str:
        where = self.where()
        return f"E{self.code}: {self.message}" + (f" ({where})" if where else "")

    def with_source(self, file: str | None = None, line: int | None = None) -> "WspcError":
        """The same error, located (keeps a location already set)."""
        return WspcError(self.code, self.message, self.file or file,
                         self.line if self.line is not None else line, self.workspace, self.point)

    def to_json(self) -> dict:
        return {"code": self.code, "name": self.name, "message": self.message,
                "file": self.file, "line": self.line}


def error_table_markdown() -> str:
    rows = ["| code | name | meaning |", "| --- | --- | --- |"]
    rows += [f"| E{c} | `{n}` | {m} |" for c, (n, m) in sorted(CODES.items())]
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover - documentation helper
    print(error_table_markdown())
